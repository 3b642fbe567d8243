"""Movie benchmark (`make bench`): frames per second of `stewart-fmu animate`, against a full redraw per frame.

A synthetic run (the platform circling at home, the paper's trajectory I as its pose, forces
and leg lengths from the model) is rendered as `animate` renders it: the still parts once,
only the moving artists per frame, the text by Pillow. The baseline, in the same process, is
what matplotlib's ``FuncAnimation.save`` does: the whole figure drawn for every frame. Both
are timed to the picture in memory, then the movie is written whole (MP4 and GIF), encoding
included, one run and two side by side.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from stewart_fmu.model.platform import StewartPlatformModel
from stewart_fmu.names import FORCE_NAMES, LEG_NAMES, POSE_NAMES
from stewart_fmu.studies.animation import DPI, PlatformAnimation
from stewart_fmu.trajectories import get_trajectory


def synthetic_run(seconds: float) -> pd.DataFrame:
    """A results table that follows trajectory I exactly: pose, reference, leg lengths, forces."""
    model = StewartPlatformModel()
    times = np.arange(round(seconds / 0.01) + 1) * 0.01
    pose, _, _ = get_trajectory("circle").evaluate(times)
    lengths = np.array([model.leg_lengths(q) for q in pose])
    columns = {"time": times}
    for i, name in enumerate(POSE_NAMES):
        columns[f"platform.{name}"] = pose[:, i]
        columns[f"trajectory.{name}_ref"] = pose[:, i]
    for i, name in enumerate(LEG_NAMES):
        columns[f"platform.{name}"] = lengths[:, i]
    for i, name in enumerate(FORCE_NAMES):
        columns[f"platform.{name}"] = 4.0 + 3.0 * np.sin(times + i)
    return pd.DataFrame(columns)


def full_redraw_rate(runs: dict[str, pd.DataFrame], frames: int) -> float:
    """Frames per second drawing the whole figure for each (matplotlib's ``FuncAnimation.save``)."""
    movie = PlatformAnimation(runs, trail=True)
    movie.figure.set_dpi(DPI)
    movie.figure.canvas.draw()
    start = time.perf_counter()
    for k in range(frames):
        movie.draw(k)
        movie.figure.canvas.draw()
        np.asarray(movie.figure.canvas.buffer_rgba())
    return frames / (time.perf_counter() - start)


def animate_rate(runs: dict[str, pd.DataFrame], frames: int) -> float:
    """Frames per second of :meth:`PlatformAnimation.frames` (the picture in memory, no encoding)."""
    pictures = PlatformAnimation(runs, trail=True).frames()
    next(pictures)  # (the still parts' one full draw)
    start = time.perf_counter()
    for _ in range(frames):
        next(pictures)
    return frames / (time.perf_counter() - start)


def movie_rate(runs: dict[str, pd.DataFrame], suffix: str, seconds: float) -> float:
    """Frames per second of a whole movie written to disk, encoding and the first full draw included."""
    movie = PlatformAnimation(runs, trail=True, duration=seconds)
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        movie.save(Path(folder) / f"movie{suffix}")
        return len(movie.times) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated seconds of movie (25 frames/s)")
    args = parser.parse_args()
    run = synthetic_run(args.seconds + 0.1)
    frames = round(args.seconds * 25)
    print(f"{'runs':>5} | {'full redraw (frames/s)':>22} | {'animate (frames/s)':>18} | ratio | MP4 | GIF")
    for count in (1, 2):
        runs = {f"run {i + 1}": run for i in range(count)}
        baseline = full_redraw_rate(runs, min(frames, 20))
        ours = animate_rate(runs, frames)
        mp4, gif = (movie_rate(runs, suffix, args.seconds) for suffix in (".mp4", ".gif"))
        print(f"{count:>5} | {baseline:22.1f} | {ours:18.1f} | {ours / baseline:5.1f} | {mp4:.1f} | {gif:.1f}")


if __name__ == "__main__":
    main()
