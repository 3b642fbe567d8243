"""A 3-D movie of the platform from a run's ``results.csv`` (``stewart-fmu animate``).

Base and platform plates with their joints, the six legs coloured by their force (or by how
close each is to its stroke ends), the reference path and the travelled path as trails, the
time and the errors as text; several runs side by side (NMPC and PID) in one movie. MP4 goes
through the ffmpeg binary that ``imageio-ffmpeg`` ships in its wheel; GIF through Pillow.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib import font_manager  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from PIL import Image, ImageDraw, ImageFont  # noqa: E402

from stewart_fmu.errors import ResultsError  # noqa: E402
from stewart_fmu.files import atomic_path
from stewart_fmu.model.platform import StewartPlatformModel
from stewart_fmu.names import FORCE_NAMES, LEG_NAMES, POSE_NAMES

COLOURINGS = ("force", "stroke")
MAX_FPS = 120.0
"""Most frames per second a movie may have."""
DPI = 160.0
"""The movies' resolution (dots per inch): 928 x 1056 pixels for one run, 1696 x 1056 for two."""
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
        self._stroke_map = plt.get_cmap("coolwarm_r")  # red at a stroke end (0), blue mid-stroke (1)
        self._font = None  # Pillow's, for the text drawn over each frame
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
            top_view.plot(*(1e3 * motion.all_reference[:, :2].T), color="tab:green", lw=0.8, ls="--", label="reference")
            path_so_far = top_view.plot([], [], color="tab:purple", lw=1.0, label="travelled")[0]
            top_view.update_datalim(1e3 * motion.pose[:, :2])  # the path drawn later stays inside the axes
            top_view.autoscale_view()
            top_view.legend(loc="upper right", fontsize=7)  # (here, not in 3-D: there it covers ticks or text)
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
        force = self.colour == "force"
        mappable = plt.cm.ScalarMappable(
            norm=self._force_scale if force else Normalize(0, 1), cmap=self._colour_map if force else self._stroke_map
        )
        label = "leg force (N)" if force else "stroke margin (0: at an end, 1: mid-stroke)"
        views = [v for v in self.figure.axes if v.name == "3d"]
        # (the pad keeps the bar clear of the last view's z label)
        self.colour_bar = self.figure.colorbar(mappable, ax=views, shrink=0.7, pad=0.2 / count, label=label)

    def stroke_margins(self, motion: RunMotion, k: int) -> np.ndarray:
        """Each leg's distance to its nearer stroke end at frame ``k``, as a share of half the stroke (0: at an end)."""
        low, high = self.model.params.L_min, self.model.params.L_max
        margin = np.minimum(motion.lengths[k] - low, high - motion.lengths[k]) / (0.5 * (high - low))
        return np.clip(margin, 0.0, 1.0)

    def _leg_colours(self, motion: RunMotion, k: int) -> list:
        """The legs' colours, by the colour bar's own map and scale (force, or stroke margin)."""
        if self.colour == "force":
            return list(self._colour_map(self._force_scale(motion.forces[k])))
        return list(self._stroke_map(self.stroke_margins(motion, k)))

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
                f"orientation error {1e3 * np.linalg.norm(error[3:]):6.3f} mrad"
            )
            changed += [view["plate"], view["joints"], view["travelled"], view["text"], view["path"], view["here"]]
            changed += view["legs"]
        return changed

    def leg_end_points(self, view: int = 0) -> np.ndarray:
        """The drawn legs' end points of one view (6, 2, 3): base then platform joint (m)."""
        return np.array([np.array(leg.get_data_3d()).T for leg in self.views[view]["legs"]])

    # -- the movie -------------------------------------------------------------------------------
    def _moving_artists(self) -> list:
        """Every artist a frame changes but its text, in drawing order."""
        names = ("travelled", "plate", "joints", "path", "here")
        return [view[name] for view in self.views for name in names] + [leg for v in self.views for leg in v["legs"]]

    def _overlay_text(self, image: Image.Image, dpi: float) -> None:
        """Draw each view's text onto ``image`` with Pillow, where matplotlib would draw it.

        Matplotlib's text costs tens of milliseconds a frame here (its glyphs are rendered at
        eight times the resolution for hinting); Pillow draws the same text in a fraction of one.
        """
        if self._font is None:
            path = font_manager.findfont(font_manager.FontProperties(family="monospace"))
            self._font = ImageFont.truetype(path, max(1, round(9 * dpi / 72)))
        drawing = ImageDraw.Draw(image)
        for view in self.views:
            text = view["text"]
            x, y = text.get_transform().transform(text.get_position())
            drawing.multiline_text((x, image.height - y), text.get_text(), fill=(0, 0, 0), font=self._font, spacing=2)

    def frames(self, dpi: float = DPI) -> Iterator[Image.Image]:
        """The movie's pictures, one per frame: an RGBA image of even width and height.

        The still parts (plates' axes, panes, ticks, the reference, the colour bar) are drawn
        once; each frame restores that picture and draws only the artists that move over it,
        which is what makes a frame cost milliseconds instead of a whole 3-D redraw. An image is
        the canvas's own memory, valid until the next one is asked for.
        """
        self.figure.set_dpi(dpi)
        canvas = self.figure.canvas
        moving = self._moving_artists()
        for artist in [*moving, *(view["text"] for view in self.views)]:
            artist.set_animated(True)  # left out of the full draw: the background has none of them
        canvas.draw()
        background = canvas.copy_from_bbox(self.figure.bbox)
        width, height = canvas.get_width_height()
        even = (0, 0, width // 2 * 2, height // 2 * 2)  # (H.264's 4:2:0 needs even sizes)
        for k in range(len(self.times)):
            canvas.restore_region(background)
            self.draw(k)
            for artist in moving:
                artist.axes.draw_artist(artist)
            image = Image.frombuffer("RGBA", (width, height), canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
            self._overlay_text(image, dpi)
            yield image if (width, height) == even[2:] else image.crop(even)

    def save(self, path: Path, progress: Callable[[int, int], None] | None = None, dpi: float = DPI) -> Path:
        """Write the movie: MP4 (``.mp4``, H.264 through imageio-ffmpeg's ffmpeg) or GIF (``.gif``, Pillow).

        ``dpi`` (dots per inch) sets its size; ``progress(frame, frames)`` is called per frame.
        """
        suffix = path.suffix.lower()
        if suffix not in (".mp4", ".gif"):
            raise ResultsError(f"{path}: {suffix or 'no suffix'} is unknown; allowed: .mp4, .gif")
        total = len(self.times)
        try:
            with atomic_path(path) as temporary:  # an interrupted movie leaves the old file, not a truncated one
                pictures = self.frames(dpi)
                if suffix == ".mp4":
                    _write_mp4(temporary, pictures, self.fps, total, progress)
                else:
                    _write_gif(temporary, pictures, self.fps, total, progress)
        finally:
            plt.close(self.figure)
        return path


def _write_mp4(
    path: Path, pictures: Iterator[Image.Image], fps: float, total: int, progress: Callable[[int, int], None] | None
) -> None:
    import imageio_ffmpeg

    first = next(pictures)
    writer = imageio_ffmpeg.write_frames(
        str(path),
        first.size,
        pix_fmt_in="rgba",
        fps=fps,
        codec="libx264",
        pix_fmt_out="yuv420p",
        macro_block_size=2,
        output_params=["-f", "mp4", "-preset", "veryfast"],  # (the default preset halves the frame rate)
        ffmpeg_log_level="fatal",  # (its stderr is ours: an interrupted movie ends with our one line, not its)
    )
    writer.send(None)
    try:
        for index, picture in enumerate(itertools.chain([first], pictures)):
            writer.send(picture.tobytes())
            if progress is not None:
                progress(index, total)
    finally:
        writer.close()


def _write_gif(
    path: Path, pictures: Iterator[Image.Image], fps: float, total: int, progress: Callable[[int, int], None] | None
) -> None:
    images: list[Image.Image] = []
    for index, picture in enumerate(pictures):
        image = picture.convert("RGB")
        if not images:  # the first frame's palette (it shows the colour bar's every colour) serves them all
            images.append(image.quantize(colors=255, method=Image.Quantize.FASTOCTREE))
        else:
            images.append(image.quantize(palette=images[0], dither=Image.Dither.NONE))
        if progress is not None:
            progress(index, total)
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)


def animate_runs(
    runs: dict[str, pd.DataFrame],
    out: Path,
    progress: bool = True,
    dpi: float = DPI,
    between_frames: Callable[[], None] | None = None,
    **options: object,
) -> tuple[Path, int]:
    """Write the movie of ``runs`` to ``out`` with a progress bar; the path and the frame count.

    ``options`` are :class:`PlatformAnimation`'s; ``dpi`` sets the movie's size;
    ``between_frames()`` is called after each frame (it may raise to stop the movie, which then
    leaves ``out`` as it was).
    """
    from tqdm import tqdm

    movie = PlatformAnimation(runs, **options)

    def after_frame(index: int, total: int) -> None:
        bar.update()
        if between_frames is not None:
            between_frames()

    with tqdm(total=len(movie.times), desc=out.name, unit="frame", disable=not progress, leave=False) as bar:
        movie.save(out, after_frame, dpi)
    return out, len(movie.times)
