"""The look is pinned (issue 20, item 0): a reference frame's luminance stays in its bands.

``constraints.txt`` pins the versions a dataset depends on (mujoco 4.0.1 and the rest);
this test renders one reference frame with each renderer and checks the Rec. 709 luma mean
and 5th/95th percentiles of its sRGB values against the figures measured with those pins.
MuJoCo 4.1.0 renders the same Filament frame about 0.7 EV darker (luma mean 0.42 -> 0.26 on
main's look, as issue 20 measured): the bands (+-0.03 on each figure) are far tighter,
so a dependency bump that shifts the look fails here rather than silently changing data.
Checked with mujoco 4.1.0 installed over the pins (2026-12-17): this reference frame measures
0.277 / 0.060 / 0.544 with Filament and fails; the classic frame stays inside its bands.
A deliberate change of the look re-measures the reference (the failure message prints it).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from simgen.render.backend import filament_problem, render_driver
from simgen.render.vulkan import mesa_version

#: The reference view: camera 0 of frame 40 of the default circle, seed 0, 120 x 160.
FRAME, H, W = 40, 120, 160
#: Measured with the pins of constraints.txt (mujoco 4.0.1, lavapipe / llvmpipe) on the
#: terminal of issue 20 (liner paints, high cubes, used ground), 2026-12-17; re-measured for
#: issue 33 (LOOK_REVISION 3: roofs in their own paint, not pale grey, which lowers p95 with
#: both renderers; dielectric paint; the sun's colour from its elevation): filament 0.416 /
#: 0.139 / 0.697, classic 0.418 / 0.136 / 0.748; and at LOOK_REVISION 6 (the world past the
#: fence, used ground, machinery, water, the land's seams), 2026-12-24.
REFERENCE = {
    "filament": {"mean": 0.405, "p5": 0.134, "p95": 0.679},
    "classic": {"mean": 0.413, "p5": 0.125, "p95": 0.729},
}
#: Half-widths of the bands. 0.7 EV darker moves the mean by ~0.15 and p95 by ~0.2.
BAND = {"mean": 0.03, "p5": 0.03, "p95": 0.03}
PINNED_MUJOCO = "4.0.1"
#: The Mesa of the lavapipe (software Vulkan) the Filament reference was measured with.
PINNED_LAVAPIPE = (25, 0)


def luma_stats(rgb: np.ndarray) -> dict[str, float]:
    """Mean, 5th and 95th percentile of Rec. 709 luma of (..., 3) uint8 sRGB, 0..1."""
    y = (rgb.astype(np.float64) / 255.0) @ np.array([0.2126, 0.7152, 0.0722])
    p5, p95 = np.percentile(y, [5, 95])
    return {"mean": float(y.mean()), "p5": float(p5), "p95": float(p95)}


def test_luma_stats_of_known_images():
    grey = np.full((10, 10, 3), 128, np.uint8)
    assert luma_stats(grey)["mean"] == pytest.approx(128 / 255)
    ramp = np.repeat(np.linspace(0, 255, 101).astype(np.uint8)[:, None], 3, 1)
    s = luma_stats(ramp)
    assert s["p5"] == pytest.approx(0.05, abs=0.01) and s["p95"] == pytest.approx(0.95, abs=0.01)


def test_the_pinned_mujoco_is_installed():
    """The reference was measured with it; another version must re-measure, not drift."""
    pins = (Path(__file__).resolve().parent.parent / "constraints.txt").read_text()
    assert f"mujoco=={PINNED_MUJOCO}" in pins
    assert mujoco.__version__ == PINNED_MUJOCO, (
        f"mujoco {mujoco.__version__} is installed, the look is pinned to {PINNED_MUJOCO}: "
        "pip install -c constraints.txt -e .")


def test_filament_draws_with_the_pinned_lavapipe():
    """The Filament reference was measured on lavapipe of Mesa 25.0 (Debian 12 backports);
    Mesa 22.3 draws the same frame to within 1 level in a few pixels, but keeps 7.5 MB a
    frame (simgen.render.filament), so the pin is a version, not a band."""
    if filament_problem() is not None:
        pytest.skip(f"Filament cannot start here: {filament_problem()}")
    driver = render_driver("filament")
    if "llvmpipe" not in driver:
        pytest.skip(f"Filament draws with {driver}: the references were measured on lavapipe")
    assert mesa_version(driver) == PINNED_LAVAPIPE, (
        f"Filament draws with {driver}; the look is pinned to lavapipe of Mesa "
        f"{'.'.join(map(str, PINNED_LAVAPIPE))}: run scripts/setup.sh as root (Debian 12: "
        "apt-get install -t bookworm-backports mesa-vulkan-drivers)")


@pytest.mark.parametrize("renderer", ["filament", "classic"])
def test_reference_frame_luma_within_bands(renderer, tmp_path):
    if renderer == "filament" and filament_problem() is not None:
        pytest.skip(f"Filament cannot start here: {filament_problem()}")
    from simgen.formations import FormationConfig
    from simgen.harbour.look import LookConfig
    from simgen.render import FrameSource, RenderPlan

    plan = RenderPlan(FormationConfig(formation="circle", frames=FRAME + 1, height=H, width=W),
                      FRAME + 1, tmp_path, renderer=renderer,
                      look=LookConfig() if renderer == "filament" else None)
    source = FrameSource(plan)
    try:
        source.set_frame(FRAME)
        rgb, _, _ = source.renderer.render(source.data)
    finally:
        source.close()
    got = luma_stats(rgb[0])
    measured = ", ".join(f"{k} {v:.3f}" for k, v in got.items())
    for key, ref in REFERENCE[renderer].items():
        assert abs(got[key] - ref) <= BAND[key], (
            f"{renderer} reference frame {key} {got[key]:.3f} is outside {ref} +- {BAND[key]} "
            f"(measured: {measured}); a dependency changed the look, or re-measure it")
