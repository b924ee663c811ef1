"""Names, constants and :class:`CorruptSettings` of ``simgen corrupt``."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from simgen import __version__
from simgen import _imagecorruptions_compat as compat
from simgen.core.errors import UsageError
from simgen.core.flags import check_bounds, command_flags, setting
from simgen.core.limits import MAX_CAMERAS
from simgen.core.schema import (  # the code table lives with the schema; re-exported here
    AIRSIM_CORRUPTION,
    CORRUPTION_CODE,
    CORRUPTION_NAMES,
    DEPTH_CORRUPTIONS,
    FAILURES,
    LIBRARY_CORRUPTIONS,
    OWN_CORRUPTIONS,
    SENSOR_CORRUPTIONS,
)

# ---------------------------------------------------------------------------------------------
# Names and constants

__all__ = ["AIRSIM_CORRUPTION", "CORRUPTION_CODE", "CORRUPTION_NAMES", "DEPTH_CORRUPTIONS",
           "FAILURES", "LIBRARY_CORRUPTIONS", "OWN_CORRUPTIONS", "SENSOR_CORRUPTIONS"]

#: The paper's six (Industrial datasets): the default of ``--corruptions``.
PAPER_CORRUPTIONS: tuple[str, ...] = (
    "motion_blur", "gaussian_noise", "shot_noise", "impulse_noise", "snow", "jpeg_compression",
)
#: Every name ``--corruptions`` takes (first-n mode).
ALL_CORRUPTIONS: tuple[str, ...] = LIBRARY_CORRUPTIONS + OWN_CORRUPTIONS
#: ``--list``'s families, in order.
FAMILIES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("imagecorruptions (Hendrycks & Dietterich, ICLR 2019)", LIBRARY_CORRUPTIONS),
    ("depth-aware (3D Common Corruptions; read depth, K, poses)", DEPTH_CORRUPTIONS),
    ("sensor (3D Common Corruptions' 2-D ones)", SENSOR_CORRUPTIONS),
    ("camera failures", FAILURES),
)
MODES: tuple[str, ...] = ("first-n", "airsim-map")
SEVERITIES = range(1, 6)
#: imagecorruptions refuses images smaller than this on either side.
MIN_IMAGE_SIDE = 32
#: Airsim-MAP: "each camera has over 50% probability of being corrupted" (When2com).
AIRSIM_P = 0.6
#: Airsim-MAP: Gaussian blur "with random kernel size from 1 to 100"; OpenCV needs odd sizes.
AIRSIM_KERNEL_SIZES: tuple[int, ...] = tuple(range(1, 100, 2))
#: Airsim-MAP's Gaussian noise: When2com gives no sigma; 5..25 grey levels (2..10 % of full
#: scale), drawn uniformly per image, is plainly visible yet leaves the scene's structure.
AIRSIM_NOISE_STD = (5.0, 25.0)
#: SeedSequence word in the camera slot for draws that concern the whole frame (airsim-map's
#: choice of cameras); camera indices never reach it.
WHOLE_FRAME = 0xFFFFFFFF

#: What ``--list`` adds after a name.
LIST_NOTES: dict[str, str] = {
    "glass_blur": (
        "slow in imagecorruptions 1.1.2: its per-pixel Python loop takes about 1-2 s per "
        "240x320 image; simgen runs a vectorised equivalent with identical output "
        "(same random draws), about 20 ms"
    ),
    "zoom_blur": "the slowest of the rest: about 0.1 s per 240x320 image",
    "fog_3d": "I = I0 t + A (1 - t), t = exp(-beta * ray distance); visibility 1000..100 m",
    "near_focus": "thin-lens defocus, focal plane near (5-20th depth percentile)",
    "far_focus": "thin-lens defocus, focal plane far (80-95th depth percentile)",
    "motion_blur_3d": "the camera's own motion between frames, reprojected with depth",
    "low_light": "exposure cut 2..20x, then photon shot + read noise",
    "iso_noise": "high-ISO shot + per-channel read noise",
    "color_quant": "5..1 bits per channel",
    "blackout": "dead sensor: a black image",
    "frozen": "the frame 1, 2, 4, 8 or 16 steps earlier, repeated",
    "occlusion": "lens dirt, a water drop or the drone's propeller over 5..45 % of the view",
    "dropout": "the robot sends nothing: available = False (rgb stored black)",
}


# ---------------------------------------------------------------------------------------------
# Settings


@dataclass(frozen=True)
class CorruptSettings:
    """How a dataset is corrupted; stored in every output shard (attr ``corruption_settings``).

    Args:
        noisy: first-n: cameras 0..noisy-1 are perturbed in every frame (required);
            airsim-map: only cameras 0..noisy-1 may be perturbed (None: all cameras).
        corruptions: first-n: names each image's corruption is drawn from (uniformly).
        severity: first-n: fixed severity 1..5, or None for uniform 1..5 per image.
        mode: ``first-n`` or ``airsim-map``.
        p: airsim-map: probability that a camera is perturbed in a frame.
        seed: corruption seed, 0 <= seed < 2**32 (independent of the render seed).
        keep_clean: also store the clean images as ``rgb_clean``.
    """

    noisy: int | None = setting(
        None, "first-n: perturb cameras 0..N-1 in every frame (required); airsim-map: only "
        "cameras 0..N-1 may be perturbed (None: all)", metavar="N", type=int, low=0,
        high=MAX_CAMERAS)
    corruptions: tuple[str, ...] = setting(
        PAPER_CORRUPTIONS, "first-n: corruptions to draw from per image; families: 'all' "
        "(imagecorruptions' 19), '3d', 'sensor', 'failures' (--list)", metavar="A,B,...",
        type=str)
    severity: int | None = setting(None, "first-n: fixed severity, or uniform 1..5 per image "
                                   "(default: random)", metavar="1..5|random", type=str)
    mode: str = setting("first-n", "first-n: the paper's Industrial noise; airsim-map: "
                        "When2com's", choices=MODES)
    p: float = setting(AIRSIM_P, f"airsim-map: chance a camera is perturbed; None: {AIRSIM_P}",
                       metavar="P", type=float)
    seed: int = setting(0, "corruption seed", low=0, high=2**32 - 1)
    keep_clean: bool = setting(False, "also store the clean images as rgb_clean")
    imagecorruptions_version: str = field(default=compat.LIBRARY_VERSION, init=False)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise UsageError(f"--mode {self.mode!r}: unknown; valid: {', '.join(MODES)}")
        object.__setattr__(self, "corruptions", tuple(dict.fromkeys(self.corruptions)))
        if not self.corruptions:
            raise UsageError("--corruptions: empty; name at least one (simgen corrupt --list)")
        unknown = [name for name in self.corruptions if name not in ALL_CORRUPTIONS]
        if unknown:
            raise UsageError(
                f"--corruptions: unknown corruption {', '.join(map(repr, unknown))}; valid: "
                f"{', '.join(ALL_CORRUPTIONS)} (simgen corrupt --list describes them)"
            )
        if self.severity is not None and self.severity not in SEVERITIES:
            raise UsageError(f"--severity {self.severity}: must be 1..5 or 'random'")
        if not 0.0 < self.p <= 1.0:  # NaN too
            raise UsageError(f"--p {self.p}: must be in (0, 1]")
        if self.mode == "first-n" and self.noisy is None:
            raise UsageError("--noisy N is required in first-n mode (cameras 0..N-1 perturbed)")
        low = 1 if self.mode == "airsim-map" else 0
        if self.noisy is not None and self.noisy < low:
            why = " in airsim-map mode (every frame has a noisy camera)" if low else ""
            raise UsageError(f"--noisy {self.noisy}: must be at least {low}{why}")
        check_bounds(self, ("seed", "noisy"))

    def noisy_cameras(self, num_cameras: int) -> int:
        """Cameras that may be perturbed (0..n-1), checked against the dataset's camera count.

        Raises:
            UsageError: if ``noisy`` exceeds ``num_cameras``.
        """
        if self.noisy is None:
            return num_cameras
        if self.noisy > num_cameras:
            low = 1 if self.mode == "airsim-map" else 0
            raise UsageError(
                f"--noisy {self.noisy}: must be {low}..{num_cameras} "
                f"(the dataset has {num_cameras} cameras)"
            )
        return self.noisy

    def to_json(self) -> dict[str, Any]:
        """The settings as a JSON-able dict (with the simgen version that applied them)."""
        return {**asdict(self), "corruptions": list(self.corruptions),
                "simgen_version": __version__}


def corrupt_command(settings: dict, source: str | Path, out: str | Path) -> str:
    """The ``simgen corrupt`` command that remakes a corrupted dataset from its recorded
    settings (:meth:`CorruptSettings.to_json`: ``dataset.json``'s ``corruption``), with
    ``--force`` (the old output is replaced). The flags come from the fields."""
    values = dict(settings)
    values.setdefault("mode", "first-n")
    if values["mode"] == "first-n":
        values["corruptions"] = ",".join(values.get("corruptions", PAPER_CORRUPTIONS))
        values["severity"] = values.get("severity") or "random"
        skip = ("p",)
    else:
        values["p"] = values.get("p", AIRSIM_P)
        skip = ("corruptions", "severity")
    values.setdefault("seed", 0)
    parts = ["simgen corrupt", str(source)]
    for name in ("noisy", "mode", "corruptions", "severity", "p", "seed", "keep_clean"):
        if name not in skip:  # in the order the flags were always written
            parts += command_flags(CorruptSettings, {name: values.get(name)})
    return " ".join([*parts, f"--out {out}", "--force"])
