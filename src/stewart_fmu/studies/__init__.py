"""Studies on top of the engines: the project's scenarios, the comparison, the robustness study, figures and movies."""
