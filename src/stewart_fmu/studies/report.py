"""Interactive ``report.html`` of a run, a comparison or a sweep: one file, plotly.js inside, no network.

Zoomable plots (tracking errors, leg forces, the controller's time per step; for a sweep each
metric against what it varies) and the metrics as a table. Plotly draws them in the browser;
its script is written into the file once, so the report opens anywhere, offline.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np
import pandas as pd
import plotly.graph_objects as go

from stewart_fmu.cosim.metrics import has_tracking, step_times, tracking_errors
from stewart_fmu.cosim.results_folder import REPORT_FILE
from stewart_fmu.files import write_text_atomically
from stewart_fmu.names import FORCE_NAMES

_STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1200px; color: #222; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: right; }
th { background: #f2f2f2; }
.plot { margin-bottom: 1em; }
"""


def _figure(figure: go.Figure, first: bool) -> str:
    """A plot as an HTML fragment; the first one carries plotly.js for them all."""
    figure.update_layout(template="plotly_white", height=380, margin={"l": 60, "r": 20, "t": 50, "b": 40})
    return figure.to_html(
        full_html=False,
        include_plotlyjs="inline" if first else False,
        config={"displaylogo": False, "responsive": True},
        div_id=None,
    )


def warm_up() -> None:
    """Lay out a throwaway plot as the report's are laid out (a figure worker's start).

    The first plot loads plotly's template and the validators of the properties it sets; done
    in a figure worker while the run runs, the report's first plot does not wait for them.
    """
    figure = go.Figure()
    figure.add_scatter(x=[0.0, 1.0], y=[1.0, 2.0], name="warm-up", line={"dash": "dot"})
    figure.update_layout(title="warm-up", xaxis_title="time (s)", yaxis_title="warm-up", yaxis_type="log")
    _figure(figure, first=False)


def _table(frame: pd.DataFrame) -> str:
    return frame.to_html(index=False, na_rep="-", float_format=lambda v: f"{v:.4g}", border=0)


def _page(title: str, figures: list[go.Figure], tables: list[tuple[str, pd.DataFrame]]) -> str:
    parts = [f"<h1>{html.escape(title)}</h1>"]
    for heading, frame in tables:
        parts += [f"<h2>{html.escape(heading)}</h2>", _table(frame)]
    parts += [f'<div class="plot">{_figure(figure, i == 0)}</div>' for i, figure in enumerate(figures)]
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head>"
        f"<body>{''.join(parts)}</body></html>\n"
    )


def _errors_figure(runs: dict[str, pd.DataFrame], title: str) -> go.Figure:
    figure = go.Figure()
    for label, frame in runs.items():
        position, orientation = tracking_errors(frame)
        figure.add_scatter(x=frame["time"], y=1e3 * np.maximum(position, 1e-9), name=f"{label}: position (mm)")
        figure.add_scatter(
            x=frame["time"], y=1e3 * orientation, name=f"{label}: orientation (mrad)", line={"dash": "dot"}
        )
    figure.update_layout(title=title, xaxis_title="time (s)", yaxis_title="error (mm, mrad; log)", yaxis_type="log")
    return figure


def _forces_figure(frame: pd.DataFrame, title: str) -> go.Figure:
    figure = go.Figure()
    for name in FORCE_NAMES:
        figure.add_scatter(x=frame["time"], y=frame[f"platform.{name}"], name=name)
    figure.update_layout(title=title, xaxis_title="time (s)", yaxis_title="leg force (N)")
    return figure


def _step_time_figure(frame: pd.DataFrame, title: str) -> go.Figure | None:
    timed = step_times(frame)
    if timed is None:
        return None
    figure = go.Figure()
    figure.add_scatter(x=timed.times, y=1e3 * timed.feedback, name=f"feedback ({timed.kind.feedback_time})")
    if timed.preparation is not None:
        figure.add_scatter(x=timed.times, y=1e3 * (timed.feedback + timed.preparation), name="feedback + preparation")
    figure.update_layout(title=title, xaxis_title="time (s)", yaxis_title="time per step (ms, log)", yaxis_type="log")
    return figure


def _metrics_frame(metrics: dict[str, dict]) -> pd.DataFrame:
    """One row per run, its scalar metrics as columns (lists and texts left out)."""
    rows = []
    for name, values in metrics.items():
        scalars = {k: v for k, v in values.items() if isinstance(v, int | float) and not isinstance(v, bool)}
        rows.append({"run": name, **scalars})
    return pd.DataFrame(rows)


def run_report(folder: Path, frame: pd.DataFrame, metrics: dict) -> Path:
    """Write ``folder/report.html`` for a run: its results table and its metrics (as in ``metrics.json``)."""
    name = folder.resolve().name
    figures = []  # (a scenario of the plant alone has no reference to track)
    if has_tracking(frame):
        figures.append(_errors_figure({name: frame}, "Tracking errors"))
    if all(f"platform.{force}" in frame for force in FORCE_NAMES):
        figures.append(_forces_figure(frame, "Leg forces"))
    step_times = _step_time_figure(frame, "The controller's time per step")
    figures += [step_times] if step_times is not None else []
    return _write(folder, _page(f"Run {name}", figures, [("Metrics", _metrics_frame({name: metrics}))]))


def comparison_report(out: Path, runs: dict[str, dict[str, pd.DataFrame]], table: pd.DataFrame) -> Path:
    """Write ``out/report.html``: the comparison's table, then per trajectory its controllers' errors and forces."""
    figures = []
    for trajectory, by_controller in runs.items():
        figures.append(_errors_figure(by_controller, f"{trajectory}: tracking errors"))
        for label, frame in by_controller.items():
            figures.append(_forces_figure(frame, f"{trajectory}, {label}: leg forces"))
    return _write(out, _page("NMPC against PID", figures, [("Comparison", table)]))


def sweep_report(out: Path, rows: pd.DataFrame, parameters: list[str]) -> Path:
    """Write ``out/report.html``: each metric against each varied parameter, per scenario, and the runs."""
    metrics = [c for c in ("rms_position_error_after_1s_m", "max_abs_force_N", "solve_time_median_s") if c in rows]
    figures = []
    for parameter in parameters:
        for metric in metrics:
            figure = go.Figure()
            for scenario, part in rows.groupby("scenario", sort=False):
                part = part.sort_values(parameter)
                figure.add_scatter(x=part[parameter], y=part[metric], mode="lines+markers", name=str(scenario))
            figure.update_layout(title=f"{metric} against {parameter}", xaxis_title=parameter, yaxis_title=metric)
            figures.append(figure)
    return _write(out, _page(f"Sweep {out.resolve().name}", figures, [("Runs", rows)]))


def _write(folder: Path, page: str) -> Path:
    path = folder / REPORT_FILE
    write_text_atomically(path, page)
    return path
