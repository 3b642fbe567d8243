"""Thin PythonFMU adapters between FMI variables and the core, and the FMU build."""
