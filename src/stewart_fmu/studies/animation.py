"""A 3-D movie of the platform from a run's ``results.csv`` (``stewart-fmu animate``).

Base and platform plates with their joints, the six legs coloured by their force (or by how
close each is to its stroke ends), the reference path and the travelled path as trails, the
time and the errors as text; several runs side by side (NMPC and PID) in one movie. MP4 goes
through the ffmpeg binary that ``imageio-ffmpeg`` ships in its wheel; GIF through Pillow.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib import animation  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402

from stewart_fmu.errors import ResultsError  # noqa: E402
from stewart_fmu.files import atomic_path
from stewart_fmu.model.platform import StewartPlatformModel
from stewart_fmu.names import FORCE_NAMES, LEG_NAMES, POSE_NAMES

COLOURINGS = ("force", "stroke")
MAX_FPS = 120.0
"""Most frames per second a movie may have."""
MAX_FRAMES = 36_000
"""Most frames one movie may have (20 minutes at 30 frames/s)."""


def _columns(frame: pd.DataFrame, component: str, names: tuple[str, ...], suffix: str = "") -> np.ndarray:
    wanted = [f"{component}.{name}{suffix}" for name in names]
    missing = [c for c in wanted if c not in frame]
    if missing:
        raise ResultsError(f"the results have no column {missing[0]!r}; a scenario run's results.csv has them")
    return frame[wanted].to_numpy()


class RunMotion:
    """The platform's motion in one run, sampled at the movie's frame times.

    Parameters
    ----------
    frame : pandas.DataFrame
        A run's results (``platform.x .. yaw``, ``platform.F1 ..``, ``platform.L1 ..`` and
        ``trajectory.x_ref ..``).
    times : numpy.ndarray
        The movie's frame times (s); each frame shows the last row at or before its time.

    """

    def __init__(self, frame: pd.DataFrame, times: np.ndarray) -> None:
        run_times = frame["time"].to_numpy()
        rows = np.clip(np.searchsorted(run_times, times + 1e-9, side="right") - 1, 0, len(frame) - 1)
        self.rows = rows
        self.time = run_times[rows]
        self.all_pose = _columns(frame, "platform", POSE_NAMES)
        self.all_reference = _columns(frame, "trajectory", POSE_NAMES, "_ref")
        self.pose = self.all_pose[rows]
        self.reference = self.all_reference[rows]
        self.forces = _columns(frame, "platform", FORCE_NAMES)[rows]
        self.lengths = _columns(frame, "platform", LEG_NAMES)[rows]


class PlatformAnimation:
    """The movie of one or several runs, one 3-D view each, side by side.

    Parameters
    ----------
    runs : dict
        Label -> results table.
    model : StewartPlatformModel, optional
        The geometry to draw (nominal by default).
    fps : float
        Frames per second of the movie.
    speed : float
        Simulated seconds per second of the movie.
    trail : bool
        Draw the reference and the travelled path.
    colour : str
        ``"force"`` (blue pulls, red pushes) or ``"stroke"`` (red near a stroke end).
    duration : float, optional
        Simulated seconds to show (the whole run by default).

    """

    def __init__(
        self,
        runs: dict[str, pd.DataFrame],
        model: StewartPlatformModel | None = None,
        fps: float = 25.0,
        speed: float = 1.0,
        trail: bool = True,
        colour: str = "force",
        duration: float | None = None,
    ) -> None:
        if not runs:
            raise ResultsError("nothing to animate: no run given")
        if not (0 < fps <= MAX_FPS and 0 < speed < math.inf):
            raise ResultsError(
                f"--fps {fps:g} and --speed {speed:g}; allowed: 0 < fps <= {MAX_FPS:g}, 0 < speed, finite"
            )
        if duration is not None and not 0 < duration < math.inf:
            raise ResultsError(f"--duration {duration:g} s; allowed: a time > 0 s")
        if colour not in COLOURINGS:
            raise ResultsError(f"--colour {colour!r}; allowed: {', '.join(COLOURINGS)}")
        self.model = model or StewartPlatformModel()
        start = max(f["time"].iloc[0] for f in runs.values())
        end = min(f["time"].iloc[-1] for f in runs.values())
        if duration is not None:
            end = min(end, start + duration)
        frames = math.floor((end - start) / speed * fps + 1e-9) + 1
        if frames > MAX_FRAMES:
            raise ResultsError(
                f"{frames} frames ({end - start:g} s of the run at --speed {speed:g} and --fps {fps:g}); allowed at "
                f"most {MAX_FRAMES}: shorten it with --duration or raise --speed"
            )
        self.times = start + speed * np.arange(frames) / fps
        self.fps = fps
        self.trail = trail
        self.colour = colour
        self.labels = list(runs)
        self.motions = [RunMotion(f, self.times) for f in runs.values()]
        peak = max(float(np.abs(m.forces).max()) for m in self.motions)
        self._force_scale = Normalize(-max(peak, 1e-9), max(peak, 1e-9))
        self._colour_map = plt.get_cmap("coolwarm")
        self._build()

    # -- the picture -----------------------------------------------------------------------
    def _build(self) -> None:
        count = len(self.motions)
        self.figure = plt.figure(figsize=(4.8 * count + 1.0, 6.6))
        grid = self.figure.add_gridspec(2, count, height_ratios=[3.0, 1.4], hspace=0.25, wspace=0.15)
        base, _ = self.model.joints(self.motions[0].pose[0])
        self.views = []
        for i, (label, motion) in enumerate(zip(self.labels, self.motions, strict=True)):
            ax = self.figure.add_subplot(grid[0, i], projection="3d")
            # Below the 3-D view, the path seen from above and magnified: centimetres, not the metre of the base.
            top_view = self.figure.add_subplot(grid[1, i])
            top_view.plot(*(1e3 * motion.all_reference[:, :2].T), color="tab:green", lw=0.8, ls="--")
            path_so_far = top_view.plot([], [], color="tab:purple", lw=1.0)[0]
            here = top_view.plot([], [], "o", color="k", ms=4)[0]
            top_view.set_aspect("equal", adjustable="datalim")
            top_view.set_xlabel("x (mm)", fontsize=8)
            top_view.set_ylabel("y (mm)", fontsize=8)
            top_view.tick_params(labelsize=7)
            top_view.grid(alpha=0.3)
            closed = np.hstack([base, base[:, :1]])
            ax.plot(*closed, color="0.35", lw=2)
            ax.scatter(*base, color="0.2", s=12)
            if self.trail:
                ax.plot(*motion.all_reference[:, :3].T, color="tab:green", lw=0.8, ls="--", label="reference")
            travelled = ax.plot([], [], [], color="tab:purple", lw=1.0, label="travelled")[0]
            plate = ax.plot([], [], [], color="k", lw=2)[0]
            joints = ax.plot([], [], [], "o", color="k", ms=3)[0]
            legs = [ax.plot([], [], [], lw=3)[0] for _ in range(6)]
            text = ax.text2D(0.02, 0.95, "", transform=ax.transAxes, fontsize=9, family="monospace", va="top")
            reach = self.model.params.r_base * 1.1
            ax.set_xlim(-reach, reach)
            ax.set_ylim(-reach, reach)
            ax.set_zlim(0.0, 0.7)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
            ax.set_zlabel("z (m)")
            ax.set_title(label)
            ax.view_init(elev=22, azim=-60)
            if self.trail:
                ax.legend(loc="lower right", fontsize=7)
            self.views.append(
                {
                    "travelled": travelled,
                    "plate": plate,
                    "joints": joints,
                    "legs": legs,
                    "text": text,
                    "path": path_so_far,
                    "here": here,
                }
            )
        mappable = plt.cm.ScalarMappable(
            norm=self._force_scale if self.colour == "force" else Normalize(0, 1), cmap=self._colour_map
        )
        label = "leg force (N)" if self.colour == "force" else "distance to a stroke end (0: at the end)"
        self.figure.colorbar(mappable, ax=[v for v in self.figure.axes if v.name == "3d"], shrink=0.7, label=label)

    def _leg_colours(self, motion: RunMotion, k: int) -> list:
        if self.colour == "force":
            return [self._colour_map(self._force_scale(f)) for f in motion.forces[k]]
        low, high = self.model.params.L_min, self.model.params.L_max
        margin = np.minimum(motion.lengths[k] - low, high - motion.lengths[k]) / (0.5 * (high - low))
        return [self._colour_map(1.0 - float(np.clip(m, 0.0, 1.0))) for m in margin]

    def draw(self, k: int) -> list:
        """Draw frame ``k``; returns the artists it changed."""
        changed = []
        for motion, view in zip(self.motions, self.views, strict=True):
            base, top = self.model.joints(motion.pose[k])
            closed = np.hstack([top, top[:, :1]])
            view["plate"].set_data_3d(*closed)
            view["joints"].set_data_3d(*top)
            for leg, colour, i in zip(view["legs"], self._leg_colours(motion, k), range(6), strict=True):
                leg.set_data_3d([base[0, i], top[0, i]], [base[1, i], top[1, i]], [base[2, i], top[2, i]])
                leg.set_color(colour)
            done = motion.all_pose[: motion.rows[k] + 1, :3]
            if self.trail:
                view["travelled"].set_data_3d(*done.T)
            view["path"].set_data(*(1e3 * done[:, :2].T))
            view["here"].set_data([1e3 * motion.pose[k, 0]], [1e3 * motion.pose[k, 1]])
            error = motion.pose[k] - motion.reference[k]
            view["text"].set_text(
                f"t = {motion.time[k]:5.2f} s\n"
                f"position error {1e3 * np.linalg.norm(error[:3]):7.3f} mm\n"
                f"orientation error {np.degrees(np.linalg.norm(error[3:])):6.3f} deg"
            )
            changed += [view["plate"], view["joints"], view["travelled"], view["text"], view["path"], view["here"]]
            changed += view["legs"]
        return changed

    def leg_end_points(self, view: int = 0) -> np.ndarray:
        """The drawn legs' end points of one view (6, 2, 3): base then platform joint (m)."""
        return np.array([np.array(leg.get_data_3d()).T for leg in self.views[view]["legs"]])

    # -- the movie -------------------------------------------------------------------------------
    def save(self, path: Path, progress: Callable[[int, int], None] | None = None, dpi: float = 80) -> Path:
        """Write the movie: MP4 (``.mp4``, H.264 through imageio-ffmpeg's ffmpeg) or GIF (``.gif``).

        ``dpi`` (dots per inch) sets its size; ``progress(frame, frames)`` is called per frame.
        """
        suffix = path.suffix.lower()
        if suffix == ".mp4":
            import imageio_ffmpeg

            plt.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
            writer = animation.FFMpegWriter(fps=self.fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
        elif suffix == ".gif":
            writer = animation.PillowWriter(fps=self.fps)
        else:
            raise ResultsError(f"{path}: {suffix or 'no suffix'} is unknown; allowed: .mp4, .gif")
        movie = animation.FuncAnimation(self.figure, self.draw, frames=len(self.times), blit=False)
        try:
            with atomic_path(path) as temporary:  # an interrupted movie leaves the old file, not a truncated one
                movie.save(str(temporary), writer=writer, dpi=dpi, progress_callback=progress)
        finally:
            plt.close(self.figure)
        return path


def animate_runs(
    runs: dict[str, pd.DataFrame], out: Path, progress: bool = True, dpi: float = 80, **options: object
) -> tuple[Path, int]:
    """Write the movie of ``runs`` to ``out`` with a progress bar; the path and the frame count.

    ``options`` are :class:`PlatformAnimation`'s; ``dpi`` sets the movie's size.
    """
    from tqdm import tqdm

    movie = PlatformAnimation(runs, **options)
    with tqdm(total=len(movie.times), desc=out.name, unit="frame", disable=not progress, leave=False) as bar:
        movie.save(out, lambda i, n: bar.update(), dpi)
    return out, len(movie.times)
