"""Issue 33, item 3: a world past the fence, measured on real Filament ``pose`` renders.

The top quarter of a pose frame looks past the terminal. On main before the hinterland
(simgen.harbour.hinterland) it was a flat plain: seeds 0-2, frames 40 and 100, all five
cameras at 120 x 160 had 16-17 % of their top-quarter pixels bare land past the fence (class
ground, its point beyond the terminal; with the hinterland 10-11 %: roads, buildings, stacks
and trains cover the rest), and the far band (pixels drawn beyond FAR_M that are not sky)
changed by 1.4-1.9 luma levels between neighbouring pixels, a uniform grey haze band (with
the hinterland's city and skyline 3.4-4.6).
"""

from __future__ import annotations

import numpy as np
import pytest

from simgen.core.conventions import CLASS_INDEX
from simgen.render.backend import filament_problem

SEEDS = (0, 1, 2)
FRAMES, H, W = (40, 100), 120, 160
#: Share of the top quarter's pixels that may be bare land past the fence (main: 16-17 %).
MAX_FLAT = 0.13
#: The far band: drawn geometry farther than this (metres of z-depth), not sky.
FAR_M = 450.0
#: Its mean luma step between neighbouring pixels (levels of 255) is at least this (main: 1.6).
MIN_FAR_STEP = 2.5


def luma(rgb: np.ndarray) -> np.ndarray:
    return rgb.astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722])


def local_std(y: np.ndarray, k: int = 5) -> np.ndarray:
    """Standard deviation of ``y`` in a k x k window around every pixel (edges replicated)."""
    from numpy.lib.stride_tricks import sliding_window_view

    p = np.pad(y, k // 2, mode="edge")
    return sliding_window_view(p, (k, k)).std(axis=(-1, -2))


def measure(rgb: np.ndarray, depth: np.ndarray, seg: np.ndarray, past: np.ndarray
            ) -> tuple[float, np.ndarray]:
    """(share of the top quarter that is bare land past the fence, the far band's horizontal
    luma steps) of one (H, W) image; ``past``: (H, W) bool, the pixel's point lies beyond the
    terminal's fence."""
    top = slice(0, rgb.shape[0] // 4)
    y = luma(rgb)
    bare = (seg == CLASS_INDEX["ground"]) & past
    far = (depth > FAR_M) & (seg != CLASS_INDEX["sky"])
    both = far[:, 1:] & far[:, :-1]
    steps = np.abs(np.diff(y, axis=1))[top][both[top]]
    return float(bare[top].mean()), steps


def render(seed: int, tmp) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    from simgen.core.conventions import backproject
    from simgen.formations import FormationConfig
    from simgen.harbour import SceneConfig, plan_layout
    from simgen.harbour.look import LookConfig
    from simgen.render import FrameSource, RenderPlan

    x0, _, x1, te = plan_layout(SceneConfig(seed=seed)).terminal

    plan = RenderPlan(FormationConfig(formation="pose", frames=200, height=H, width=W,
                                      seed=seed), 200, tmp, renderer="filament",
                      look=LookConfig())
    source = FrameSource(plan)
    out = []
    try:
        for f in FRAMES:
            source.set_frame(f)
            rgb, depth, seg = source.renderer.render(source.data)
            for c in range(len(rgb)):
                p = backproject(depth[c], source.K[c], source.poses[f][c])
                with np.errstate(invalid="ignore"):
                    past = (p[..., 1] > 0) & ((p[..., 0] < x0 - 1) | (p[..., 0] > x1 + 1)
                                              | (p[..., 1] > te + 1))
                out.append((rgb[c], depth[c], seg[c], past))
    finally:
        source.close()
    return out


def figures(images) -> tuple[float, float]:
    flats, far = [], []
    for rgb, depth, seg, past in images:
        f, band = measure(rgb, depth, seg, past)
        flats.append(f)
        far.append(band)
    band = np.concatenate(far)
    return float(np.mean(flats)), float(band.mean()) if band.size else 0.0


def test_local_std_and_measure_on_known_images():
    flat = np.full((8, 8), 100.0)
    assert np.allclose(local_std(flat), 0.0)
    rgb = np.full((8, 8, 3), 100, np.uint8)
    seg = np.full((8, 8), CLASS_INDEX["ground"], np.uint8)
    depth = np.full((8, 8), 600.0, np.float32)
    past = np.ones((8, 8), bool)
    share, steps = measure(rgb, depth, seg, past)
    assert share == 1.0 and steps.size == 14 and steps.max() == 0.0
    rgb[:, ::2, :] = 200  # stripes: structure in the far band
    assert measure(rgb, depth, seg, past)[1].min() == pytest.approx(100.0)
    assert measure(rgb, depth, seg, ~past)[0] == 0.0


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    if filament_problem() is not None:
        pytest.skip(f"Filament cannot start here: {filament_problem()}")
    return {seed: render(seed, tmp_path_factory.mktemp(f"s{seed}")) for seed in SEEDS}


@pytest.mark.parametrize("seed", SEEDS)
def test_the_top_quarter_is_not_an_empty_plain(frames, seed):
    flat, _ = figures(frames[seed])
    assert flat <= MAX_FLAT, f"seed {seed}: {flat:.1%} of the top quarter is bare land"


def test_the_far_band_is_not_a_uniform_grey(frames):
    _, spread = figures([im for seed in SEEDS for im in frames[seed]])
    assert spread >= MIN_FAR_STEP, f"far band luma step {spread:.2f} levels"
