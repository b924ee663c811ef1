"""Geometry is the same bits whatever numpy's CPU dispatch: the cameras' poses, the
intrinsics and a fisheye's mapping computed as an AVX-512 host and as an AVX2 host compute
them (``simgen.core.portable``; docs/determinism.md)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from simgen.core import portable
from simgen.core.dispatch import AVX512_TARGETS, DISPATCH_ENV

REPO = Path(__file__).resolve().parents[1]
#: numpy's dispatch of an AVX2-only host, on a host with AVX-512.
AVX2_NUMPY = {DISPATCH_ENV: AVX512_TARGETS}
#: numpy's own dispatch of this host, every target kept (the test suite runs pinned, as the
#: simgen command does: tests/conftest.py).
OWN_NUMPY = {DISPATCH_ENV: ""}

GEOMETRY = r"""
import hashlib, json
import numpy as np
from simgen.core.conventions import camera_fovy, intrinsics
from simgen.core.lens import Lens
from simgen.formations import FormationConfig, drone_bodies, trajectory

def h(a):
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()

out = {}
area = (-180.0, 160.0, -120.0, 90.0)
for formation in ("pose", "circle", "rotation"):
    for path_seed in range(4):
        config = FormationConfig(formation=formation, frames=120, path_seed=path_seed)
        poses, times = trajectory(config, area)
        out[f"{formation}-{path_seed}"] = h(poses)
        out[f"{formation}-{path_seed}-bodies"] = h(np.concatenate(
            [np.concatenate(drone_bodies(p), axis=None) for p in poses[::7]]))
for height, width in ((96, 128), (240, 320), (480, 640), (1080, 1920)):
    fovy = camera_fovy("drone", height, width)
    out[f"K-{height}"] = h(np.concatenate([[fovy], intrinsics(fovy, height, width).ravel()]))
grid = np.stack(np.meshgrid(np.linspace(-1.6, 1.6, 301), np.linspace(-1.2, 1.2, 201)), -1)
for model, k in (("fisheye", (0.05, -0.01, 0.002, 0.0)),
                 ("brown-conrady", (-0.12, 0.03, 0.0, 0.0))):
    lens = Lens(model, k)
    distorted = lens.distort(grid.reshape(-1, 2))
    out[model] = h(distorted)
    out[model + "-back"] = h(lens.undistort(distorted))
print(json.dumps(out))
"""


def _geometry(env: dict[str, str] | None = None) -> dict[str, str]:
    done = subprocess.run([sys.executable, "-c", GEOMETRY], cwd=REPO, capture_output=True,
                          text=True, env={**os.environ, **(env or {})}, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _has_avx512() -> bool:
    try:
        return " avx512f " in Path("/proc/cpuinfo").read_text().replace("\n", " ")
    except OSError:
        return False


def test_geometry_is_the_same_bits_with_an_avx2_hosts_numpy() -> None:
    if not _has_avx512():
        pytest.skip("this host has no AVX-512: numpy dispatches as an AVX2 host already")
    ours, theirs = _geometry(OWN_NUMPY), _geometry(AVX2_NUMPY)
    assert ours.keys() == theirs.keys() and len(ours) == 32
    assert [k for k in ours if ours[k] != theirs[k]] == []


def test_numpys_own_dispatch_would_move_the_headings() -> None:
    """What the module guards against: with AVX-512, np.arctan2 is not the C library's (the
    headings of the paths differed in the last bit in 11 of 80 frames)."""
    if not _has_avx512():
        pytest.skip("this host has no AVX-512: np.arctan2 is the C library's here")
    code = ("import numpy as np; from simgen.core import portable; "
            "y, x = np.random.default_rng(0).uniform(-50, 50, (2, 5000)); "
            "print(int((np.arctan2(y, x) != portable.arctan2(y, x)).sum()))")
    counts = {}
    for name, env in (("own", OWN_NUMPY), ("avx2", AVX2_NUMPY)):
        done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                              text=True, env={**os.environ, **env}, timeout=120)
        assert done.returncode == 0, done.stderr[-2000:]
        counts[name] = int(done.stdout.split()[-1])
    assert counts["own"] > 100 and counts["avx2"] == 0


def test_portable_functions_are_the_c_librarys_value_by_value() -> None:
    rng = np.random.default_rng(1)
    x = rng.uniform(-1.5, 1.5, (7, 9))
    y = rng.uniform(-3, 3, (9,))
    got = portable.arctan2(y, x)  # broadcast like numpy
    assert got.shape == (7, 9) and got.dtype == np.float64
    assert all(got[i, j] == math.atan2(y[j], x[i, j]) for i in range(7) for j in range(9))
    assert all(a == math.tan(v) for a, v in zip(portable.tan(x).ravel(), x.ravel(), strict=True))
    assert all(a == math.atan(v) for a, v in zip(portable.arctan(x).ravel(), x.ravel(),
                                                    strict=True))
    assert portable.arctan2(1.0, 1.0).shape == () and float(portable.tan(0.0)) == 0.0
    np.testing.assert_allclose(portable.arctan2(y, x), np.arctan2(y, x), rtol=0, atol=1e-15)


BOTH_PATHS = r"""
import json, math
import numpy as np
from simgen.core import portable

rng = np.random.default_rng(2)
special = [0.0, -0.0, 5e-324, -1e-300, 1e-8, 1.0, -1.0, math.pi / 2, -math.pi / 2, 1e15,
           -1e300, math.inf, -math.inf, math.nan]
x = np.concatenate([rng.uniform(-4, 4, 50000), rng.uniform(-1e6, 1e6, 5000), special])
y = np.concatenate([rng.uniform(-4, 4, 50000), rng.uniform(-1e6, 1e6, 5000), special[::-1]])

def same(got, want):
    got, want = np.asarray(got), np.asarray(want)
    nan = np.isnan(want)
    return bool(np.array_equal(np.isnan(got), nan) and np.array_equal(
        got[~nan].view(np.int64), want[~nan].view(np.int64)))

libm_tan = [math.tan(v) if math.isfinite(v) else math.nan for v in x]
print(json.dumps({"numpy": portable.numpy_is_c_library(),
                  "arctan2": same(portable.arctan2(y, x), [math.atan2(b, a) for a, b in zip(x, y)]),
                  "arctan": same(portable.arctan(x), [math.atan(v) for v in x]),
                  "tan": same(portable.tan(x), libm_tan)}))
"""


def test_both_paths_give_the_c_librarys_bits() -> None:
    """numpy's loop where it is the C library's (the command's dispatch), :mod:`math` value by
    value where it is not (this host's own dispatch, with AVX-512): the same bits either way,
    signed zeros, infinities and NaN included."""
    for name, env in (("avx2", AVX2_NUMPY), ("own", OWN_NUMPY)):
        done = subprocess.run([sys.executable, "-c", BOTH_PATHS], cwd=REPO, capture_output=True,
                              text=True, env={**os.environ, **env}, timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        got = json.loads(done.stdout.strip().splitlines()[-1])
        assert got["arctan2"] and got["arctan"] and got["tan"], (name, got)
        if name == "avx2":
            assert got["numpy"] is True
        elif _has_avx512():
            assert got["numpy"] is False
