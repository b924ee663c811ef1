"""The container yard of the harbour: boxes, block plans, paints and stacks (pure numpy).

:func:`plan_yard` plans every block of the layout's yard as an RTG block of a real terminal
(an RTG spans six rows and a truck lane; a bay holds 20 ft or 40 ft boxes; stacks are 4-5
high in export blocks, lower in import blocks and at the working face): bays of one length
across six rows, a target height per block, empty bays at the working face, reefer racks. A
:class:`Stacker` adds every stack of the scene (yard, ship decks, trailers) to the layout's
containers, its colours allocated by fleet share (:class:`_Paints`) and its high cubes by
count. The module knows the layout only through what it is handed (blocks, the colour strip,
the container list), so :mod:`simgen.harbour.layout` imports it and not the other way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simgen.harbour.config import (
    CONTAINER_20FT,
    CONTAINER_40FT,
    CONTAINER_HEIGHT,
    CONTAINER_PAINTS,
    HIGH_CUBE_HEIGHT,
    HIGH_CUBE_SHARE,
    LEG_LANE,
    REEFER_TIERS,
    ROW_PITCH,
    ROWS_PER_BLOCK,
    SLOT_PITCH,
    STRIP_COLOURS,
    TRUCK_LANE,
    SceneConfig,
)

Rect = tuple[float, float, float, float]  # (x0, y0, x1, y1), metres


@dataclass(frozen=True)
class Container:
    """One container: bottom centre (x, y, z), long axis along x or y, 20/40 ft, colour,
    standard (2.591 m) or high cube (2.896 m)."""

    x: float
    y: float
    z: float
    along_x: bool
    forty: bool
    colour: int  # palette index (= strip[tile])
    tile: int  # row of the container atlas (see container_strip); >= STRIP_COLOURS: high cube
    high: bool = False  # high cube

    @property
    def height(self) -> float:
        """Outer height, metres."""
        return HIGH_CUBE_HEIGHT if self.high else CONTAINER_HEIGHT

    @property
    def teu(self) -> int:
        """Twenty-foot equivalent units: 1 or 2."""
        return 2 if self.forty else 1

    def bounds(self) -> tuple[float, float, float, float, float, float]:
        """(xmin, ymin, zmin, xmax, ymax, zmax) of the container, metres."""
        length, width, _ = CONTAINER_40FT if self.forty else CONTAINER_20FT
        hx, hy = (length / 2, width / 2) if self.along_x else (width / 2, length / 2)
        return (self.x - hx, self.y - hy, self.z, self.x + hx, self.y + hy,
                self.z + self.height)


@dataclass(frozen=True)
class YardBlock:
    """The plan of one container block.

    Attributes:
        rect: (x0, y0, x1, y1) of the block band, metres (gross area: rows, truck lane,
            crane leg lanes).
        target: the stack height most stacks reach, tiers.
        reefer: a racked reefer block.
        face: +1 or -1, the side (along x) of the working face; a run of empty bays lies
            there (more empty bays are spread along the block).
        bays: (x centre, forty) of every bay, in order along x.
        used: indices into ``bays`` of the bays in use.
    """

    rect: Rect
    target: int
    reefer: bool
    face: int
    bays: tuple[tuple[float, bool], ...]
    used: frozenset[int]


def fleet_shares() -> np.ndarray:
    """(n,) float64 share of the boxes of each of CONTAINER_PAINTS, summing to 1."""
    shares = np.array([share for *_, share in CONTAINER_PAINTS], np.float64)
    return shares / shares.sum()


def reefer_colour() -> int:
    """Palette index of the reefers' white."""
    return [name for name, *_ in CONTAINER_PAINTS].index("white")


def colour_strip(rng: np.random.Generator) -> np.ndarray:
    """(STRIP_LEN,) int palette indices: the strip's colour order, then the same again for the
    high-cube copies of the tiles.

    Each paint gets tiles in proportion to its fleet share (largest remainders, at least
    one), laid out in runs of one line (the big lines in two), in a shuffled order; the
    reefers' white gets one run of REEFER_TIERS. A stack uses a window of the strip, so its
    boxes come in runs of one line, as in a yard where a line's boxes arrive and leave
    together.
    """
    shares, white = fleet_shares(), reefer_colour()
    n = len(shares)
    tiles = np.ones(n, int)
    tiles[white] = REEFER_TIERS
    quota = shares * STRIP_COLOURS
    while tiles.sum() < STRIP_COLOURS:
        tiles[int(np.argmax(quota - tiles))] += 1
    runs: list[list[int]] = []
    for colour, k in enumerate(tiles):
        if k >= 5 and colour != white:  # a big line in two runs
            runs += [[colour] * (k // 2), [colour] * (k - k // 2)]
        else:
            runs.append([colour] * int(k))
    while True:  # no two runs of one line side by side
        order = [runs[i] for i in rng.permutation(len(runs))]
        if all(a[0] != b[0] for a, b in zip(order[:-1], order[1:], strict=True)):
            break
    strip = np.array([c for run in order for c in run])
    return np.concatenate([strip, strip])


class _Paints:
    """Hands out windows of the colour strip so that the boxes' colours follow the fleet
    shares: allocation by share, not independent draws, so every seed matches them.

    Each stack takes the window that brings the running colour counts closest to the
    shares (squared error, a little noise to vary ties), preferring, when it costs little,
    the top colour of the stack before it (so neighbouring stacks form runs of one line).
    """

    def __init__(self, strip: np.ndarray, rng: np.random.Generator) -> None:
        self.strip, self.rng = strip[:STRIP_COLOURS], rng
        self.shares = fleet_shares()
        self.counts = np.zeros(len(self.shares))
        onehot = np.eye(len(self.shares))[self.strip]  # (STRIP_COLOURS, n)
        self._cum = np.concatenate([np.zeros((1, len(self.shares))), onehot.cumsum(0)])
        self.last_top = -1

    def window(self, tiers: int) -> int:
        """First tile (top box) of a window of ``tiers`` tiles; counts its colours."""
        starts = np.arange(STRIP_COLOURS - tiers + 1)
        adds = self._cum[starts + tiers] - self._cum[starts]  # (starts, n) boxes per colour
        total = self.counts.sum() + tiers
        cost = ((self.counts + adds - self.shares * total) ** 2).sum(1)
        cost = cost + self.rng.uniform(0.0, 0.6, len(starts))
        cost = cost - 0.8 * (self.strip[starts] == self.last_top)
        best = int(np.argmin(cost))
        self.counts += adds[best]
        self.last_top = int(self.strip[best])
        return best


def _white_window(strip: np.ndarray, tiers: int) -> int:
    """First tile of a window of ``tiers`` white (reefer) tiles of the strip."""
    white = strip[:STRIP_COLOURS] == reefer_colour()
    for start in range(STRIP_COLOURS - tiers + 1):
        if white[start:start + tiers].all():
            return start
    raise AssertionError("the strip holds no white run of that length")


#: A reefer rack frame across a block at a bay gap: x, y0, y1, height (metres).
Rack = tuple[float, float, float, float]


def plan_yard(config: SceneConfig, blocks: list[Rect], rng: np.random.Generator,
              stacker: Stacker, empties: np.random.Generator | None = None
              ) -> tuple[list[YardBlock], list[Rack]]:
    """Every block planned as an RTG block of a terminal; the stacks go to ``stacker``.

    A block is a row of bays across its six rows, each bay one length (20 ft in one slot,
    40 ft in two), in runs of several bays of one length. ``fill`` of the bays are used;
    the empty ones are a run at the block's working face and single bays spread along it
    (:func:`_spread_empties`, drawn from ``empties``, by default ``rng``).
    Each block has a target height (export blocks ``max_tier``, import blocks one lower)
    that most stacks reach, give or take one or two tiers, and the stacks step down
    at the working face. Reefer blocks hold 40 ft high cubes, white, in racks at most
    REEFER_TIERS high.

    Returns:
        (the plan of every block, the reefer racks' frames).
    """
    yard: list[YardBlock] = []
    racks: list[Rack] = []
    n_blocks = len(blocks)
    reefer = set(rng.choice(n_blocks, config.reefer_blocks, replace=False).tolist()) if (
        config.reefer_blocks) else set()
    for b, (bx0, by0, bx1, by1) in enumerate(blocks):
        n_slots = int((bx1 - bx0) // SLOT_PITCH)
        sx0 = bx0 + ((bx1 - bx0) - n_slots * SLOT_PITCH) / 2
        is_reefer = b in reefer
        bays = _bays(rng, n_slots, is_reefer)
        fill = float(np.clip(config.fill + rng.normal(0.0, 0.03), config.fill - 0.05,
                             config.fill + 0.05))
        if is_reefer:
            target = min(REEFER_TIERS, config.max_tier)
        else:
            target = config.max_tier if rng.random() < 0.65 else max(1, config.max_tier - 1)
        face = 1 if rng.random() < 0.5 else -1  # the working face looks towards +x or -x
        order = list(range(len(bays))) if face == 1 else list(range(len(bays)))[::-1]
        slots = np.cumsum([bays[k][1] for k in order])  # slots of the first k + 1 bays
        used = int(np.searchsorted(slots, fill * n_slots - 0.5)) + 1 if fill > 0 else 0
        in_use = _spread_empties(rng if empties is None else empties, order, bays, used)
        yard.append(YardBlock((bx0, by0, bx1, by1), target, is_reefer, face,
                                  tuple((sx0 + (s + w / 2) * SLOT_PITCH, w == 2)
                                        for s, w in bays), frozenset(in_use)))
        for d, k in enumerate(in_use[::-1]):  # d: bays from the working face
            s, width = bays[k]
            x = sx0 + (s + width / 2) * SLOT_PITCH
            forty = width == 2
            if is_reefer and not forty:  # a lone slot at the block's end stays empty
                continue
            cap = target - 1 if d == 0 else target  # the face bay is dug down
            for row in range(ROWS_PER_BLOCK):
                y = by0 + LEG_LANE + TRUCK_LANE + 0.25 + (row + 0.5) * ROW_PITCH
                tiers = _stack_height(rng, target, config.max_tier, cap)
                if is_reefer:
                    stacker.stack(x, y, 0.0, True, tiers, _white_window(stacker.strip, tiers),
                                  high=True)
                else:
                    stacker.stack(x, y, 0.0, forty, tiers)
        if is_reefer:  # a rack frame at every bay gap of the used bays, and at both ends
            height = target * HIGH_CUBE_HEIGHT + 0.3
            gaps = sorted({round(sx0 + s * SLOT_PITCH, 3) for k in in_use
                           for s in (bays[k][0], bays[k][0] + bays[k][1])})
            y0 = by0 + LEG_LANE + TRUCK_LANE + 0.25
            for gx in gaps:
                racks.append((gx, y0, y0 + ROWS_PER_BLOCK * ROW_PITCH, height))
    return yard, racks


#: Share of a block's empty slots that lie in the run at its working face (at least
#: FACE_RUN_SLOTS, room for a reach stacker); the rest are single bays along the block,
#: where a vessel's boxes have left (a real yard's empties are spread, not one bare end).
FACE_SHARE, FACE_RUN_SLOTS = 0.6, 3


def _spread_empties(rng: np.random.Generator, order: list[int],
                    bays: list[tuple[int, int]], used: int) -> list[int]:
    """Which bays are in use, in ``order`` (from the far end to the working face): as many
    slots as the first ``used`` bays of ``order`` hold, the empties split between a run at
    the face (FACE_SHARE of the empty slots, at least FACE_RUN_SLOTS) and single empty
    bays spread along the block, never two side by side, nor next to the face run, nor at
    the far end."""
    n = len(bays)
    empty_slots = sum(bays[k][1] for k in order[used:])
    face, slots = n, 0  # the face run: order[face:]
    while face > 0 and slots < max(FACE_SHARE * empty_slots, min(FACE_RUN_SLOTS,
                                                                  empty_slots)):
        face -= 1
        slots += bays[order[face]][1]
    spare = empty_slots - slots
    empty: set[int] = set()
    for i in rng.permutation(np.arange(1, face - 1)) if face > 2 else []:
        if spare <= 0:
            break
        width = bays[order[int(i)]][1]
        if width <= spare and int(i) - 1 not in empty and int(i) + 1 not in empty:
            empty.add(int(i))
            spare -= width
    while spare > 0 and face > 0:  # no room for more single gaps: a longer run at the face
        face -= 1
        if face in empty:
            empty.discard(face)
        else:
            spare -= bays[order[face]][1]
    return [order[i] for i in range(face) if i not in empty]


def _bays(rng: np.random.Generator, n_slots: int, reefer: bool) -> list[tuple[int, int]]:
    """(first slot, slots) of every bay of a block: runs of 40 ft (2 slots) or 20 ft bays."""
    out: list[tuple[int, int]] = []
    s = 0
    while s < n_slots:
        width = 2 if reefer or rng.random() < 0.65 else 1
        for _ in range(int(rng.integers(2, 7))):
            if s + width > n_slots:
                width = 1
            if s >= n_slots:
                break
            out.append((s, width))
            s += width
    return out


#: Stack height around the block's target: P(target - 2), P(target - 1), P(target),
#: P(target + 1) (clipped to max_tier, so at the target in export blocks).
_HEIGHT_SPREAD = ((-2, 0.05), (-1, 0.17), (0, 0.6), (1, 0.18))


def _stack_height(rng: np.random.Generator, target: int, max_tier: int, cap: int) -> int:
    """Tiers of one stack: the block's target give or take 1-2, at most ``cap``."""
    steps, probs = zip(*_HEIGHT_SPREAD, strict=True)
    tiers = target + int(rng.choice(steps, p=probs))
    return int(np.clip(tiers, 1, min(max_tier, cap)))


class Stacker:
    """Adds stacks to ``containers`` (a layout's list): colours by fleet share
    (:class:`_Paints`) on the colour ``strip`` (:func:`colour_strip`), high cubes by count
    (HIGH_CUBE_SHARE of the 40 ft boxes), tiers exactly one on another."""

    def __init__(self, strip: np.ndarray, containers: list[Container],
                 rng: np.random.Generator, fleet: np.random.Generator | None = None) -> None:
        self.strip, self.containers, self.rng = strip, containers, rng
        self.paints = _Paints(strip, rng)
        self.forty = self.high = 0
        #: Draws the boxes that trucks carry (:meth:`fleet_tile`), apart from the yard's.
        self.fleet = fleet if fleet is not None else np.random.default_rng(0)

    def fleet_tile(self) -> int:
        """A strip tile of a paint drawn by fleet share, independently of the yard's
        allocator: trucks bring boxes of the whole fleet mix, whatever block they go to
        (the allocator, nearly balanced by then, handed trailers runs of one or two
        paints)."""
        colour = int(self.fleet.choice(len(self.paints.shares), p=self.paints.shares))
        tiles = np.flatnonzero(self.strip[:STRIP_COLOURS] == colour)
        return int(self.fleet.choice(tiles))

    def _is_high(self, forty: bool, tiers: int) -> bool:
        if not forty:
            return False
        gap = HIGH_CUBE_SHARE * (self.forty + tiers) - self.high
        return bool(gap + self.rng.uniform(-1.0, 1.0) > tiers / 2)

    def stack(self, x: float, y: float, z: float, forty: bool, tiers: int,
              start: int | None = None, high: bool | None = None, along_x: bool = True
              ) -> None:
        """A stack of ``tiers`` containers standing at height ``z``.

        Its colours are a window of the colour strip, top container first (``start``: its
        first tile; None: the paint allocator's choice), so each face of the whole stack is
        one quad textured with that run of the atlas; high cubes use the hatched copies.
        """
        if tiers == 0:
            return
        if start is None:
            start = self.paints.window(tiers)
        if high is None:
            high = self._is_high(forty, tiers)
        if forty:
            self.forty += tiers
            self.high += tiers * high
        height = HIGH_CUBE_HEIGHT if high else CONTAINER_HEIGHT
        offset = STRIP_COLOURS if high else 0
        for t in range(tiers):
            tile = start + tiers - 1 - t
            self.containers.append(Container(x, y, z + t * height, along_x, forty,
                                             int(self.strip[tile]), tile + offset, high))
