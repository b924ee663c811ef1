"""The camera chain (issue 20, item 9): ``--camera paper|drone`` in K and the shard, and the
Filament look's colour grading, vignette and bloom, varied by the weathers and --randomize."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import h5py
import mujoco
import numpy as np
import pytest

from simgen.core.conventions import DRONE_DIAGONAL_FOV_DEG, camera_fovy, intrinsics
from simgen.harbour import SceneConfig
from simgen.harbour.look import (
    GRADE_RANGES,
    WEATHER_DEFAULTS,
    WEATHERS,
    LookConfig,
    LookError,
    randomized,
)
from simgen.render.backend import filament_problem

REPO = Path(__file__).resolve().parent.parent
#: The issue's band for a mild vignette: corner over centre brightness.
VIGNETTE_BAND = (0.75, 0.9)


def _simgen(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "simgen", *args], capture_output=True,
                          text=True, cwd=cwd)


def _diagonal_fov(K: np.ndarray, height: int, width: int) -> float:
    """Degrees across the image diagonal (MuJoCo spreads fovy over the full H rows)."""
    return math.degrees(2 * math.atan(math.hypot(height, width) / 2 / K[1, 1]))


@pytest.mark.parametrize("size", [(240, 320), (480, 640), (128, 160), (300, 300)])
def test_drone_camera_spans_84_degrees_across_the_diagonal(size):
    h, w = size
    fovy = camera_fovy("drone", h, w)
    assert _diagonal_fov(intrinsics(fovy, h, w), h, w) == pytest.approx(DRONE_DIAGONAL_FOV_DEG)
    assert camera_fovy("paper", h, w) == 90.0
    with pytest.raises(ValueError, match="'fisheye' is not one of: paper, drone"):
        camera_fovy("fisheye", h, w)


def test_render_records_the_drone_camera_in_k_and_the_shard(tmp_path):
    out = tmp_path / "drone"
    done = _simgen("render", "--renderer", "classic", "--camera", "drone", "--frames", "2",
                   "--height", "48", "--width", "64", "--frames-per-shard", "2", "--out",
                   str(out), "--no-progress", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    fovy = camera_fovy("drone", 48, 64)
    with h5py.File(out / "shard-00000.h5", "r") as f:
        assert f.attrs["camera"] == "drone"
        assert f.attrs["mujoco_version"] == mujoco.__version__  # shards keep the versions
        assert f.attrs["fovy_deg"] == pytest.approx(fovy)
        K = f["K"][()]
        assert K.shape == (2, 5, 3, 3) or K.shape[-2:] == (3, 3)
        np.testing.assert_allclose(K.reshape(-1, 3, 3)[0], intrinsics(fovy, 48, 64))
        assert _diagonal_fov(K.reshape(-1, 3, 3)[0], 48, 64) == pytest.approx(84.0)
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["render"]["camera"] == "drone"
    assert meta["fovy_deg"] == pytest.approx(fovy)
    # the remake command carries the camera, and resuming with it keeps the shard
    again = _simgen("render", "--renderer", "classic", "--camera", "drone", "--frames", "2",
                    "--height", "48", "--width", "64", "--frames-per-shard", "2", "--out",
                    str(out), "--no-progress", "--resume", cwd=tmp_path)
    assert again.returncode == 0, again.stderr


@pytest.mark.parametrize("args, message", [
    (("--camera", "fisheye"), "--camera 'fisheye' is not one of: paper, drone"),
    (("--camera", "drone", "--fovy", "70"), "--camera drone sets the field of view"),
])
def test_bad_camera_is_one_line_exit_2_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "bad"
    done = _simgen("render", "--renderer", "classic", *args, "--frames", "2", "--height", "48",
                   "--width", "64", "--out", str(out), "--no-progress", cwd=tmp_path)
    assert done.returncode == 2
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_weathers_grade_differently_and_randomize_varies_the_chain():
    resolved = {w: LookConfig(weather=w).resolved() for w in WEATHERS}
    for key in GRADE_RANGES:
        for w in WEATHERS:
            lo, hi = GRADE_RANGES[key]
            assert lo <= resolved[w][key] <= hi
    assert resolved["overcast"]["temperature"] < 0 < resolved["clear"]["temperature"]
    assert all(resolved[w]["bloom"] > 0 for w in WEATHERS)
    scene = SceneConfig()
    looks = [randomized(scene, LookConfig(), np.random.default_rng([7, i]))[1]
             for i in range(40)]
    for key in GRADE_RANGES:
        values = [getattr(look, key) for look in looks]
        assert len(set(values)) == len(values)  # every shard its own
    vignettes = [look.vignette for look in looks]
    base = WEATHER_DEFAULTS["clear"]["vignette"]
    assert min(vignettes) >= base - 0.03 and max(vignettes) <= base + 0.03
    with pytest.raises(LookError, match="bloom 0.9 is outside 0..0.3"):
        LookConfig(bloom=0.9)


def _corner_centre(gain: np.ndarray) -> float:
    h, w = gain.shape
    k = max(2, h // 15)
    centre = gain[h // 2 - k:h // 2 + k, w // 2 - k:w // 2 + k].mean()
    corners = np.mean([gain[:k, :k].mean(), gain[:k, -k:].mean(), gain[-k:, :k].mean(),
                       gain[-k:, -k:].mean()])
    return float(corners / centre)


def test_vignette_is_mild_and_labels_do_not_see_the_chain(tmp_path):
    """Corner / centre brightness of the lens fall-off, 0.75-0.9: the same frame rendered
    with the vignette on and off; depth and segmentation stay identical."""
    if filament_problem() is not None:
        pytest.skip(f"Filament cannot start here: {filament_problem()}")
    from simgen.formations import FormationConfig
    from simgen.render import FrameSource, RenderPlan
    from simgen.render.filament import FilamentRenderer

    h, w = 120, 160
    plan = RenderPlan(FormationConfig(formation="circle", frames=41, height=h, width=w), 41,
                      tmp_path, renderer="filament", look=LookConfig())
    source = FrameSource(plan)
    source.set_frame(40)
    source.renderer.close()
    # A copy: the process keeps one compiled harbour for every FrameSource of it, and a flag
    # left off here would turn the vignette off for every later render in this process.
    model = copy.deepcopy(source.model)
    flag = model.numeric("filament.vignette.enabled").data
    luma = {}
    labels = {}
    for on in (1.0, 0.0):
        flag[:] = on
        with FilamentRenderer(model, h, w, source.geom_class) as r:
            rgb, depth, seg = r.render(source.data)
        luma[on] = (rgb.astype(np.float64) / 255.0) @ [0.2126, 0.7152, 0.0722]
        labels[on] = (depth, seg)
    ratio = _corner_centre((luma[1.0] / np.maximum(luma[0.0], 1e-3)).mean(0))
    assert VIGNETTE_BAND[0] <= ratio <= VIGNETTE_BAND[1], ratio
    np.testing.assert_array_equal(labels[1.0][1], labels[0.0][1])
    np.testing.assert_array_equal(labels[1.0][0], labels[0.0][0])


def test_bloom_glows_around_bright_surfaces_only():
    from simgen.harbour.look import bloom

    rgb = np.full((1, 64, 96, 3), 40, np.uint8)
    rgb[0, 28:36, 44:52] = 255  # a white box
    out = bloom(rgb, 0.08)
    assert out.shape == rgb.shape and out.dtype == np.uint8
    assert out[0, 26, 48, 0] > rgb[0, 26, 48, 0]  # glare just outside the box
    assert np.array_equal(out[0, :8, :8], rgb[0, :8, :8])  # far away: untouched
    assert np.array_equal(bloom(rgb, 0.0), rgb)
    assert np.array_equal(bloom(rgb, 0.08), out)  # deterministic
    dark = np.full((2, 48, 64, 3), 150, np.uint8)  # nothing above the threshold
    assert np.array_equal(bloom(dark, 0.08), dark)
