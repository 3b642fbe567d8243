"""The 3-D movie: its frame count, and the legs it draws end at the joints of the model's inverse kinematics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from stewart_fmu.cli import main
from stewart_fmu.cosim.ssp import SSD_FILE
from stewart_fmu.model.platform import StewartPlatformModel
from stewart_fmu.names import POSE_NAMES
from stewart_fmu.studies.animation import PlatformAnimation
from stewart_fmu.studies.catalogue import scenario_xml


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    """A 0.6 s run of trajectory II with the NMPC, written as `stewart-fmu run` writes it."""
    folder = tmp_path_factory.mktemp("animate")
    (folder / "scenario").mkdir()
    (folder / "scenario" / SSD_FILE).write_text(scenario_xml("circle_osc", "nmpc", fmu_folder=str(fmu_dir)))
    out = folder / "run"
    assert main(["run", str(folder / "scenario"), "--stop-time", "0.6", "--no-progress", "--out", str(out)]) == 0
    return out


def test_gif_has_a_frame_per_sample_and_legs_end_at_the_joints(run_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "clip.gif"
    assert main(["animate", str(run_folder), "--out", str(out), "--fps", "10", "--trail", "--no-progress"]) == 0
    with Image.open(out) as movie:
        assert movie.n_frames == 7  # t = 0, 0.1, ..., 0.6 s
        assert movie.size[0] >= 2 * 464 and movie.size[1] >= 2 * 528  # twice the first movies' size per side
    frame = pd.read_csv(run_folder / "results.csv")
    model = StewartPlatformModel()
    animation = PlatformAnimation({"run": frame}, model, fps=10.0)
    for k in (0, 3, 6):
        animation.draw(k)
        pose = frame.loc[frame["time"].sub(animation.times[k]).abs().idxmin(), [f"platform.{n}" for n in POSE_NAMES]]
        base, top = model.joints(pose.to_numpy(dtype=float))
        ends = animation.leg_end_points()
        assert np.allclose(ends[:, 0], base.T, atol=1e-12) and np.allclose(ends[:, 1], top.T, atol=1e-12)
        # and those joints are the inverse kinematics': each leg is as long as the plant's L_i
        lengths = frame.loc[pose.name, [f"platform.L{i}" for i in range(1, 7)]].to_numpy(dtype=float)
        assert np.allclose(np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1), lengths, atol=1e-9)


def test_mp4_of_two_runs_side_by_side(run_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "both.mp4"
    assert (
        main(
            [
                "animate",
                str(run_folder),
                "--compare",
                str(run_folder),
                "--out",
                str(out),
                "--fps",
                "10",
                "--colour",
                "stroke",
                "--no-progress",
            ]
        )
        == 0
    )
    assert out.read_bytes()[4:8] == b"ftyp" and out.stat().st_size > 5_000  # an MP4 container


def test_a_folder_without_results_is_one_line(tmp_path: Path, capsys) -> None:
    assert main(["animate", str(tmp_path), "--out", str(tmp_path / "x.gif")]) == 1
    assert "results.csv" in capsys.readouterr().err


@pytest.mark.parametrize("colour", ["stroke", "force"])
def test_the_rendered_leg_colours_are_the_colour_bar_s(run_folder: Path, colour: str) -> None:
    from mpl_toolkits.mplot3d import proj3d

    frame = pd.read_csv(run_folder / "results.csv")
    model = StewartPlatformModel()
    frame["platform.L1"] = model.params.L_min + 0.004  # leg 1 read as 4 mm from its stroke end
    animation = PlatformAnimation({"run": frame}, model, fps=10.0, colour=colour)
    pictures = animation.frames(dpi=80)
    for _ in range(4):  # the fourth frame, t = 0.3 s
        picture = np.asarray(next(pictures).convert("RGB"), dtype=float) / 255
    bar = animation.colour_bar
    k, motion, ax = 3, animation.motions[0], animation.views[0]["legs"][0].axes
    values = animation.stroke_margins(motion, k) if colour == "stroke" else motion.forces[k]
    expected = bar.cmap(bar.norm(values))[:, :3]
    if colour == "stroke":
        assert expected[0, 0] > 0.6 > expected[0, 2]  # the leg near its end is red on the bar ...
    ends = animation.leg_end_points()
    for leg in range(6):  # ... and is drawn so: pixels along each leg have the bar's colour for it
        points = [ends[leg, 0] + s * (ends[leg, 1] - ends[leg, 0]) for s in np.linspace(0.2, 0.45, 6)]
        distances = []
        for point in points:
            x, y, _ = proj3d.proj_transform(*point, ax.get_proj())
            column, row = ax.transData.transform((x, y))
            pixel = picture[picture.shape[0] - int(round(row)), int(round(column))]
            distances.append(np.abs(pixel - expected[leg]).max())
        assert min(distances) < 0.06, (leg, min(distances))
