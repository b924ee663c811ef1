"""The parts of the harbour's layout that its planners share: roads, buildings and vehicles
(the terminal's in :mod:`simgen.harbour.layout`, the world past the fence in
:mod:`simgen.harbour.hinterland`), their sizes, and the flight area.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from simgen.harbour.config import (
    APRON_WIDTH,
    BLOCK_DEPTH,
    EMPTY_HANDLER,
    ROAD_WIDTH,
    STRADDLE_CARRIER,
    STS_BACKREACH_CLEARANCE,
    SceneConfig,
)
from simgen.harbour.mesh import rot_z
from simgen.harbour.yard import Rect, Stacker

#: Car paints by world share (index into palettes.json "vehicle": red, blue, white, yellow,
#: green, dark grey, black, silver, grey; the paint makers' popularity reports, see
#: TERMINAL-FACTS): white 35 %, black 19 %, grey 16 %, silver 9 %, blue 8 %, red 6 %, the
#: rest 7 %; four cars in five are white, black, grey or silver.
CAR_PAINTS = np.array([0.06, 0.08, 0.35, 0.03, 0.04, 0.08, 0.19, 0.09, 0.08])
CAR_PAINTS = CAR_PAINTS / CAR_PAINTS.sum()
#: A car park's bay, metres: width (along x, between the white lines) and depth; a car park
#: has two rows of bays along each long side, their centres PARKING_ROWS_M from that side.
CAR_BAY_M = (2.7, 5.0)
PARKING_ROWS_M = (3.0, 9.0)
#: Metres from a car park's west end to its first bay's centre, and the least room left
#: at its east end.
PARKING_END_M = (2.5, 2.0)
#: Trucks: cab length plus the gap to the trailer; the trailer deck is a container's floor.
TRUCK_CAB = 2.8  # cab length plus the gap to the trailer
TRAILER_DECK = 1.45  # trailer deck height: a container's floor
TRACTOR_CAB = 4.0  # terminal tractor ahead of its chassis (fifth wheel under the deck)
#: Reach stacker: length with the boom stowed, width, height of the raised boom (metres).
REACH_STACKER = (11.5, 4.2, 9.0)


@dataclass(frozen=True)
class Road:
    """A road rectangle; ``axis`` is the direction of travel ("x", "y") or "plain" (junction)."""

    rect: Rect
    axis: str


@dataclass(frozen=True)
class Building:
    kind: str  # "warehouse", "office", "workshop", "industrial", "tank"
    rect: Rect
    height: float
    style: int


#: Vehicle kinds: a road truck (cab and trailer), a terminal tractor (short offset cab and a
#: skeletal 40 ft yard chassis), a parked chassis, a reach stacker, a straddle carrier, an
#: empty-container handler (the last two drawn by :mod:`simgen.harbour.machinery`).
VEHICLE_KINDS = ("road", "tractor", "chassis", "reach", "straddle", "handler")


@dataclass(frozen=True)
class Truck:
    """A vehicle of the terminal (see VEHICLE_KINDS): centre of its footprint, heading."""

    x: float  # centre of the footprint
    y: float
    yaw: float  # heading
    cab: int  # vehicle palette index
    trailer: str  # "40", "20" or "none"
    kind: str = "road"
    lift: float = 0.0  # a straddle carrier's or handler's spreader height, metres

    @property
    def front(self) -> float:
        """Length ahead of the trailer deck (cab), metres; a straddle carrier's or an empty
        handler's whole length."""
        return {"road": TRUCK_CAB, "tractor": TRACTOR_CAB, "chassis": 0.0,
                "reach": REACH_STACKER[0], "straddle": STRADDLE_CARRIER[0],
                "handler": EMPTY_HANDLER[0]}[self.kind]

    @property
    def length(self) -> float:
        """Footprint length, metres."""
        return self.front + {"40": 13.0, "20": 7.2, "none": 0.0}[self.trailer]


def overlaps(r: Rect, others: Iterable[Rect], margin: float) -> bool:
    """Whether ``r`` comes within ``margin`` metres of any of ``others``."""
    return any(r[0] < o[2] + margin and o[0] < r[2] + margin and
               r[1] < o[3] + margin and o[1] < r[3] + margin for o in others)


def add_vehicle(lay: Any, stacker: Stacker, truck: Truck, loaded: bool,
                 along_x: bool) -> None:
    """``truck`` (into ``lay.trucks``, a :class:`~simgen.harbour.layout.Layout`) and, if
    ``loaded`` and it has a trailer, a container on its deck."""
    lay.trucks.append(truck)
    if loaded and truck.trailer != "none":
        deck = np.array([-truck.front / 2, 0.0, 0.0])  # the deck's centre, behind the cab
        p = np.array([truck.x, truck.y, 0.0]) + rot_z(truck.yaw) @ deck
        stacker.stack(float(p[0]), float(p[1]), TRAILER_DECK, truck.trailer == "40", 1,
                      stacker.fleet_tile(), along_x=along_x)


def parking_columns(rect: Rect) -> np.ndarray:
    """(n,) float64 x of the bay centres of a car park ``rect`` along its long sides."""
    return np.arange(rect[0] + PARKING_END_M[0], rect[2] - PARKING_END_M[1], CAR_BAY_M[0])


def parking_rows(rect: Rect) -> tuple[float, ...]:
    """y of the centres of a car park's four rows of bays (two along each long side)."""
    near, far = PARKING_ROWS_M
    return (rect[1] + near, rect[1] + far, rect[3] - far, rect[3] - near)


def flight_area(config: SceneConfig) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax), metres: where the formation centre may fly.

    The container yard between the quay road and the back road, kept 15 m inside the
    terminal's ends along the quay and STS_BACKREACH_CLEARANCE inland of the apron, where
    the quay cranes' backreach rises to 55 m.
    """
    half = config.yard_length / 2
    yard_end = APRON_WIDTH + ROAD_WIDTH + config.yard_setback \
        + config.block_rows * (BLOCK_DEPTH + ROAD_WIDTH)
    return (-half + 15.0, half - 15.0, APRON_WIDTH + STS_BACKREACH_CLEARANCE, yard_end)
