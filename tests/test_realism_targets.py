"""Issue 33's measured targets, on real Filament renders of ``pose`` frames (120 x 160) and on
the layouts of seeds 0-4.

- Container paint (item 1): sunlit roof pixels (seg container, normal up from the depth, the
  sun not blocked: a MuJoCo ray towards the sun) have a median L* below sunlit ground's, and
  at most 10 % of them are above L* 75 (main: median 66 over 58, 32 % above 75).
- Fleets (items 1 and 4): no paint covers more than 40 % of loaded trailers (main: 76 % in
  seed 0) and at least 70 % of cars are white, black, grey or silver (main: about 33 %).
- Light with a colour (items 5 and 8): sunlit ground at 18:30 has R/B >= 1.15 x noon's
  (main: 0.98 against 1.08) and overcast container colourfulness is >= 25 (main: 15-17).
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from test_yard import colourfulness, srgb_to_lab

from simgen.core.conventions import CLASS_INDEX, backproject
from simgen.harbour import SceneConfig, plan_layout
from simgen.harbour.layout import CAR_PAINTS, TRAILER_DECK, sun_direction
from simgen.render.backend import filament_problem

SEEDS = range(5)
#: Indices of palettes.json "vehicle" that are white, dark grey, black, silver, grey.
NEUTRAL_CARS = (2, 5, 6, 7, 8)
FRAMES, H, W = (40, 100, 160), 120, 160


# --------------------------------------------------------------------------------------------
# fleets (layout data, no rendering)
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def layouts():
    return {seed: plan_layout(SceneConfig(seed=seed)) for seed in SEEDS}


def test_car_paint_shares_are_the_worlds():
    assert len(CAR_PAINTS) == 9 and CAR_PAINTS.sum() == pytest.approx(1.0)
    assert CAR_PAINTS[list(NEUTRAL_CARS)].sum() >= 0.75


def test_most_cars_are_white_black_grey_or_silver(layouts):
    cars = [c[3] for lay in layouts.values() for c in lay.cars]
    assert len(cars) >= 50
    share = np.mean([c in NEUTRAL_CARS for c in cars])
    assert share >= 0.70, f"{share:.0%} of {len(cars)} cars are white/black/grey/silver"


@pytest.mark.parametrize("seed", SEEDS)
def test_no_paint_covers_most_loaded_trailers(layouts, seed):
    boxes = [c.colour for c in layouts[seed].containers if abs(c.z - TRAILER_DECK) < 1e-6]
    assert len(boxes) >= 10
    paint, n = Counter(boxes).most_common(1)[0]
    assert n / len(boxes) <= 0.40, f"paint {paint} on {n} of {len(boxes)} loaded trailers"


# --------------------------------------------------------------------------------------------
# renders
# --------------------------------------------------------------------------------------------

def _sunlit(model, data, points: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """(H, W) bool: the point sees the sun (a ray towards it from just above hits nothing)."""
    import mujoco

    mujoco.mj_forward(model, data)
    out = np.zeros(points.shape[:2], bool)
    to_sun = -np.asarray(sun, np.float64)
    geom = np.zeros(1, np.int32)
    for v, u in zip(*np.nonzero(np.isfinite(points).all(-1)), strict=True):
        start = points[v, u] + 0.05 * to_sun + np.array([0.0, 0.0, 0.02])
        out[v, u] = mujoco.mj_ray(model, data, start, to_sun, None, 1, -1, geom) < 0
    return out


def _up(points: np.ndarray) -> np.ndarray:
    """(H, W) bool: the surface's normal (from neighbouring points) points up."""
    n = np.cross(np.gradient(points, axis=1), np.gradient(points, axis=0))
    n /= np.linalg.norm(n, axis=-1, keepdims=True) + 1e-12
    return np.abs(n[..., 2]) > 0.97


def _render(tmp, weather: str = "clear", hour: float | None = None) -> list[dict]:
    from simgen.formations import FormationConfig
    from simgen.harbour.look import LookConfig, sun_from_hour
    from simgen.render import FrameSource, RenderPlan

    if filament_problem() is not None:
        pytest.skip(f"Filament cannot start here: {filament_problem()}")
    scene = {}
    if hour is not None:
        elevation, azimuth = sun_from_hour(hour)
        scene = {"sun_elevation_deg": elevation, "sun_azimuth_deg": azimuth}
    plan = RenderPlan(FormationConfig(formation="pose", frames=200, height=H, width=W), 200,
                      tmp, scene_params=scene, renderer="filament",
                      look=LookConfig(weather=weather))
    source = FrameSource(plan)
    out = []
    try:
        for f in FRAMES:
            source.set_frame(f)
            rgb, depth, seg = source.renderer.render(source.data)
            points = backproject(depth[0], source.K[0], source.poses[f][0])
            lit = _sunlit(source.model, source.data, points,
                          sun_direction(plan.scene_config()))
            up = _up(points) & np.isfinite(points).all(-1)
            out.append({"rgb": rgb[0], "seg": seg[0], "lit_up": lit & up})
    finally:
        source.close()
    return out


def _pixels(frames: list[dict], cls: str, sunlit: bool = True) -> np.ndarray:
    return np.concatenate([f["rgb"][(f["seg"] == CLASS_INDEX[cls])
                                    & (f["lit_up"] if sunlit else True)] for f in frames])


def _rb(frames: list[dict]) -> float:
    g = _pixels(frames, "ground").astype(np.float64)
    return float(g[:, 0].mean() / g[:, 2].mean())


@pytest.fixture(scope="module")
def clear(tmp_path_factory):
    return _render(tmp_path_factory.mktemp("clear"))


@pytest.fixture(scope="module")
def noon(tmp_path_factory):
    return _render(tmp_path_factory.mktemp("noon"), hour=12.0)


@pytest.fixture(scope="module")
def evening(tmp_path_factory):
    return _render(tmp_path_factory.mktemp("evening"), hour=18.5)


@pytest.fixture(scope="module")
def overcast(tmp_path_factory):
    return _render(tmp_path_factory.mktemp("overcast"), weather="overcast")


def test_sunlit_roofs_sit_darker_than_sunlit_ground(clear):
    roofs = srgb_to_lab(_pixels(clear, "container"))[:, 0]
    ground = srgb_to_lab(_pixels(clear, "ground"))[:, 0]
    assert len(roofs) > 500 and len(ground) > 500
    assert np.median(roofs) < np.median(ground), (np.median(roofs), np.median(ground))
    assert np.mean(roofs > 75) <= 0.10, f"{np.mean(roofs > 75):.1%} of roof pixels above L* 75"


def test_evening_sun_is_warmer_than_noon(noon, evening):
    ratio = _rb(evening) / _rb(noon)
    assert ratio >= 1.15, f"R/B at 18:30 {_rb(evening):.3f}, noon {_rb(noon):.3f}"


def test_overcast_keeps_its_colours(overcast):
    c = colourfulness(_pixels(overcast, "container", sunlit=False))
    assert c >= 25.0, f"overcast container colourfulness {c:.1f}"
