"""Formations: a path seed apart from the harbour seed, and the loop length that bounds a
trajectory (``simgen render`` refuses one that flies onto its own start)."""

from __future__ import annotations

import numpy as np
import pytest

from simgen.cli import main
from simgen.formations import (
    FormationConfig,
    flight_distance,
    loop_length,
    trajectory,
    wrap_warning,
)
from simgen.harbour import SceneConfig, flight_area
from simgen.render.shard import render_command

AREA = flight_area(SceneConfig(seed=0))


def test_no_path_seed_is_the_harbour_seed_and_stores_nothing() -> None:
    """Datasets made before ``path_seed`` existed keep their settings (and shard bytes)."""
    old = FormationConfig(formation="pose", frames=12, seed=3)
    same = FormationConfig(formation="pose", frames=12, seed=3, path_seed=3)
    assert "path_seed" not in old.to_json()
    assert same.to_json()["path_seed"] == 3
    np.testing.assert_array_equal(trajectory(old, AREA)[0], trajectory(same, AREA)[0])


@pytest.mark.parametrize("formation", ["circle", "pose"])
def test_path_seed_flies_another_path_over_the_same_harbour(formation: str) -> None:
    a = FormationConfig(formation=formation, frames=30, seed=0)
    b = FormationConfig(formation=formation, frames=30, seed=0, path_seed=1)
    pa, pb = trajectory(a, AREA)[0], trajectory(b, AREA)[0]
    # The ring centres start tens of metres apart, and stay inside the same flight area.
    start = np.linalg.norm(pa[0, :, :2, 3].mean(0) - pb[0, :, :2, 3].mean(0))
    assert start > 10.0
    xmin, xmax, ymin, ymax = AREA
    for p in (pa, pb):
        assert (xmin <= p[..., 0, 3]).all() and (p[..., 0, 3] <= xmax).all()
        assert (ymin <= p[..., 1, 3]).all() and (p[..., 1, 3] <= ymax).all()
    # The same path seed gives the same path whatever else is asked (determinism).
    np.testing.assert_array_equal(pb, trajectory(
        FormationConfig(formation=formation, frames=30, seed=0, path_seed=1), AREA)[0])


def test_loop_length_is_one_lap_of_the_path() -> None:
    """A trajectory of exactly one lap ends where it started."""
    config = FormationConfig(formation="circle", frames=10, seed=0, path_seed=2)
    lap = loop_length(config, AREA)
    assert 100.0 < lap < 2000.0
    # fps chosen so that frame 9 lies one lap (and a hair) from frame 0.
    one_lap = FormationConfig(formation="circle", frames=10, seed=0, path_seed=2,
                              speed=3.0, fps=9 * 3.0 / lap * (1 - 1e-12))
    poses = trajectory(one_lap, AREA)[0]
    np.testing.assert_allclose(poses[-1, :, :3, 3], poses[0, :, :3, 3], atol=1e-6)
    assert flight_distance(one_lap) == pytest.approx(lap)
    assert "past the" in wrap_warning(one_lap, AREA)


def test_wrap_warning_names_the_most_frames_that_fit() -> None:
    config = FormationConfig(formation="pose", frames=100, seed=0)
    assert wrap_warning(config, AREA) is None  # 59 m of a ~500 m loop
    lap = loop_length(config, AREA)
    most = int(np.ceil(lap / config.speed * config.fps))
    assert wrap_warning(FormationConfig(formation="pose", frames=most, seed=0), AREA) is None
    warning = wrap_warning(FormationConfig(formation="pose", frames=most + 1, seed=0), AREA)
    assert f"use at most --frames {most} per flight" in warning


def test_render_warns_about_a_wrapping_trajectory(tmp_path, capsys) -> None:
    """4 frames at 100 m/s and 0.5 frames/s fly 800 m, past the loop: rendered, with one
    warning line."""
    out = tmp_path / "wraps"
    code = main(["render", "--frames", "4", "--speed", "100", "--fps", "0.5",
                 "--frames-per-shard", "4",
                 "--height", "32", "--width", "40", "--renderer", "classic", "--out", str(out),
                 "--no-progress"])
    assert code == 0 and (out / "dataset.json").is_file()
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "--frames 4 at --speed 100 m/s" in warnings[0]
    assert "--path-seed" in warnings[0]


def test_render_command_keeps_the_path_seed() -> None:
    config = FormationConfig(formation="circle", frames=4, seed=0, path_seed=7)
    cmd = render_command({"formation": config.to_json()}, "out")
    assert "--path-seed 7" in cmd and "--seed 0" in cmd
    assert "--path-seed" not in render_command(
        {"formation": FormationConfig(frames=4).to_json()}, "out")
