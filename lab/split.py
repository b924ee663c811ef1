"""How far a flight plan holds its validation and test flights from the training ground,
computed from the trajectories and the cameras alone (no rendering): the distance from every
ring centre of a held-out flight to every training ring centre, and the share of the ground a
held-out camera sees that a training camera saw.

Ground is the plane z = 0 (the yard) in cells of :data:`CELL` metres; a camera sees a cell when
a ray through one of its pixels (every :data:`PIXEL_STEP`-th row and column) meets the ground
there within :data:`MAX_RANGE` metres of it. Buildings, stacks and cranes are ignored: the
figure is the ground the views cover, not what they show unoccluded.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

#: Ground cells (metres), the range a camera counts as seeing, and the pixel subsampling.
CELL = 5.0
MAX_RANGE = 100.0
PIXEL_STEP = 4
#: What the plan must hold: every held-out ring centre this far (metres) from every
#: training ring centre, and at most this share of a held-out flight's seen cells seen in
#: training.
MIN_CENTRE_DISTANCE = 60.0
MAX_SEEN_SHARE = 0.20


def seen_cells(poses: np.ndarray, K: np.ndarray, height: int, width: int,
               max_range: float = MAX_RANGE, cell: float = CELL,
               step: int = PIXEL_STEP) -> set[tuple[int, int]]:
    """The ground cells (i, j) = floor((x, y) / cell) that the cameras ``poses`` (..., 4, 4),
    camera-to-world in OpenCV axes, see within ``max_range`` metres."""
    v, u = np.mgrid[0:height:step, 0:width:step]
    pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=1)
    rays = pix @ np.linalg.inv(K).T  # (P, 3) camera frame
    poses = poses.reshape(-1, 4, 4)
    out: set[tuple[int, int]] = set()
    for pose in poses:
        d = rays @ pose[:3, :3].T  # (P, 3) world
        origin = pose[:3, 3]
        down = d[:, 2] < -1e-9
        t = np.where(down, -origin[2] / np.where(down, d[:, 2], -1.0), np.inf)
        hit = origin + t[:, None] * d
        keep = down & (np.linalg.norm(hit - origin, axis=1) <= max_range)
        cells = np.floor(hit[keep, :2] / cell).astype(np.int64)
        out |= set(map(tuple, cells.tolist()))
    return out


@dataclass(frozen=True)
class FlightView:
    """One flight's ring centres (F, 2) and the ground cells its cameras see."""

    name: str
    centres: np.ndarray
    seen: frozenset


def flight_view(name: str, config, area: tuple[float, float, float, float]) -> FlightView:
    """:class:`FlightView` of a :class:`~simgen.formations.FormationConfig` over ``area``
    (the harbour's flight area)."""
    from simgen.core.conventions import intrinsics
    from simgen.formations import centre_path, trajectory

    poses, _ = trajectory(config, area)
    K = intrinsics(config.fovy_deg, config.height, config.width)
    return FlightView(name, centre_path(config, area),
                      frozenset(seen_cells(poses, K, config.height, config.width)))


@dataclass(frozen=True)
class Separation:
    """How far one held-out flight is from the training flights."""

    flight: str
    min_distance: float  # metres, nearest pair of ring centres
    seen_share: float  # share of its seen cells that a training camera saw

    @property
    def held_out(self) -> bool:
        return self.min_distance >= MIN_CENTRE_DISTANCE and self.seen_share <= MAX_SEEN_SHARE


def separation(held_out: FlightView, training: Iterable[FlightView]) -> Separation:
    """:class:`Separation` of ``held_out`` from every flight of ``training``."""
    training = list(training)
    centres = np.concatenate([t.centres for t in training])
    d = np.linalg.norm(held_out.centres[:, None, :] - centres[None, :, :], axis=2)
    seen = frozenset().union(*(t.seen for t in training))
    share = len(held_out.seen & seen) / max(1, len(held_out.seen))
    return Separation(held_out.name, float(d.min()), share)


def plan_separations(scale, seed: int, formations: Sequence[str]) -> list[Separation]:
    """Every validation and test flight of every formation of a workspace (``scale``,
    ``seed``) against the training flights of all ``formations`` (the warm start trains on
    all of them)."""
    from lab.workspace import flight_config
    from simgen.harbour import SceneConfig, flight_area

    flights = scale.flights.plan(seed)
    views: dict[str, list[FlightView]] = {"train": [], "held_out": []}
    for formation in formations:
        for f in flights:
            if f.role == "unseen":
                continue
            config = flight_config(scale, formation, f)
            area = flight_area(SceneConfig(seed=f.harbour_seed, **dict(f.scene)))
            role = "train" if f.role == "train" else "held_out"
            views[role].append(flight_view(f"{formation}-{f.name}", config, area))
    return [separation(v, views["train"]) for v in views["held_out"]]
