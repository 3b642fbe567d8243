"""Interactive ``report.html`` of a run, a comparison or a sweep: one file, plotly.js inside, no network.

Zoomable plots (tracking errors, leg forces, the controller's time per step; for a sweep each
metric against what it varies) and the metrics as a table. Plotly draws them in the browser;
its script is written into the file once, so the report opens anywhere, offline.

The plots are written as plotly's figure data (traces and layout, nested as plotly.js reads
them) and serialised without plotly's property validation, which is most of what building
them through ``plotly.graph_objects`` costs (docs/benchmarks.md); a test validates every kind
of plot instead.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import plotly.io as pio

from stewart_fmu.cosim.metrics import has_tracking, step_times, tracking_errors
from stewart_fmu.cosim.results_folder import REPORT_FILE
from stewart_fmu.files import write_text_atomically
from stewart_fmu.names import FORCE_NAMES

Figure = dict[str, Any]
"""A plotly figure as data: ``{"data": [trace, ...], "layout": {...}}``."""
TEMPLATE = "plotly_white"
"""The plotly template every plot is drawn with."""

_STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1200px; color: #222; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: right; }
th { background: #f2f2f2; }
.plot { margin-bottom: 1em; }
"""


def _scatter(x: object, y: object, name: str, **style: Any) -> dict[str, Any]:
    """A line trace of ``y`` against ``x`` (arrays or series)."""
    return {"type": "scatter", "x": np.asarray(x), "y": np.asarray(y), "name": name, **style}


def _plot(traces: list[dict[str, Any]], title: str, x_title: str, y_title: str, log_y: bool = False) -> Figure:
    """A figure of ``traces`` with its title and axis titles (the y axis logarithmic with ``log_y``)."""
    y_axis: dict[str, Any] = {"title": {"text": y_title}, **({"type": "log"} if log_y else {})}
    return {
        "data": traces,
        "layout": {"title": {"text": title}, "xaxis": {"title": {"text": x_title}}, "yaxis": y_axis},
    }


def laid_out(figure: Figure, template: dict[str, Any]) -> Figure:
    """``figure`` as the report writes it: with the ``template`` (:func:`template_data`), its height and margins."""
    layout = {**figure["layout"], "template": template, "height": 380, "margin": {"l": 60, "r": 20, "t": 50, "b": 40}}
    return {**figure, "layout": layout}


def _figure(figure: Figure, first: bool, template: dict[str, Any]) -> str:
    """A plot as an HTML fragment; the first one carries plotly.js for them all."""
    return pio.to_html(
        laid_out(figure, template),
        full_html=False,
        include_plotlyjs="inline" if first else False,
        config={"displaylogo": False, "responsive": True},
        div_id=None,
        validate=False,
    )


def template_data() -> dict[str, Any]:
    """The plotly template of :data:`TEMPLATE` as data."""
    return pio.templates[TEMPLATE].to_plotly_json()


def warm_up() -> None:
    """Write a throwaway plot as the report's are written (a figure worker's start): plotly's template and JSON."""
    plot = _plot([_scatter([0.0, 1.0], [1.0, 2.0], "warm-up")], "warm-up", "time (s)", "warm-up", log_y=True)
    _figure(plot, first=False, template=template_data())


def _table(frame: pd.DataFrame) -> str:
    return frame.to_html(index=False, na_rep="-", float_format=lambda v: f"{v:.4g}", border=0)


def _page(title: str, figures: list[Figure], tables: list[tuple[str, pd.DataFrame]]) -> str:
    parts = [f"<h1>{html.escape(title)}</h1>"]
    for heading, frame in tables:
        parts += [f"<h2>{html.escape(heading)}</h2>", _table(frame)]
    template = template_data()
    parts += [f'<div class="plot">{_figure(figure, i == 0, template)}</div>' for i, figure in enumerate(figures)]
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head>"
        f"<body>{''.join(parts)}</body></html>\n"
    )


def _errors_figure(runs: dict[str, pd.DataFrame], title: str) -> Figure:
    traces = []
    for label, frame in runs.items():
        position, orientation = tracking_errors(frame)
        traces.append(_scatter(frame["time"], 1e3 * np.maximum(position, 1e-9), f"{label}: position (mm)"))
        traces.append(_scatter(frame["time"], 1e3 * orientation, f"{label}: orientation (mrad)", line={"dash": "dot"}))
    return _plot(traces, title, "time (s)", "error (mm, mrad; log)", log_y=True)


def _forces_figure(frame: pd.DataFrame, title: str) -> Figure:
    traces = [_scatter(frame["time"], frame[f"platform.{name}"], name) for name in FORCE_NAMES]
    return _plot(traces, title, "time (s)", "leg force (N)")


def _step_time_figure(frame: pd.DataFrame, title: str) -> Figure | None:
    timed = step_times(frame)
    if timed is None:
        return None
    traces = [_scatter(timed.times, 1e3 * timed.feedback, f"feedback ({timed.kind.feedback_time})")]
    if timed.preparation is not None:
        traces.append(_scatter(timed.times, 1e3 * (timed.feedback + timed.preparation), "feedback + preparation"))
    return _plot(traces, title, "time (s)", "time per step (ms, log)", log_y=True)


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
    return _write(out, _page(f"Sweep {out.resolve().name}", _sweep_figures(rows, parameters), [("Runs", rows)]))


def _sweep_figures(rows: pd.DataFrame, parameters: list[str]) -> list[Figure]:
    """Each metric of the sweep's ``rows`` against each of its ``parameters``, a line per scenario."""
    metrics = [c for c in ("rms_position_error_after_1s_m", "max_abs_force_N", "solve_time_median_s") if c in rows]
    figures = []
    for parameter in parameters:
        for metric in metrics:
            traces = []
            for scenario, part in rows.groupby("scenario", sort=False):
                part = part.sort_values(parameter)
                traces.append(_scatter(part[parameter], part[metric], str(scenario), mode="lines+markers"))
            figures.append(_plot(traces, f"{metric} against {parameter}", parameter, metric))
    return figures


def _write(folder: Path, page: str) -> Path:
    path = folder / REPORT_FILE
    write_text_atomically(path, page)
    return path
