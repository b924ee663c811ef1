"""The paper's findings (Zhou et al., Sec. V-C) counted on a set of numbers, and the verdict
of ours against the paper's: agrees, half agrees or disagrees, from whatever numbers a run
gives.

1. Message passing with spatial encoding (mp-pose) beats the single-robot baseline under noise.
2. baseline-mp (every robot's features mixed without a graph) is the worst method.
3. The spatial encoding (mp-pose over mp) helps more where the views overlap more.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from lab.paper import TABLE_I, TABLE_II
from lab.scale import DATASET_LABELS, NOISE_LEVELS
from lab.tables import METRICS

Value = Callable[[str, str, int, str], "float | None"]

#: A count is an agreement when it reaches this share of the paper's own count, and half of
#: one above HALF of it (claims 1 and 2; claim 3 agrees or not, by its sign).
AGREE, HALF = 0.75, 0.25


def gain_text(gain: float | None) -> str:
    """A relative gain as printed: percent to 0.1 point, signed; ``n/a`` when unknown."""
    return "n/a" if gain is None else f"{100 * gain:+.1f}%"


@dataclass(frozen=True)
class Count:
    """One claim on one dataset: ``hits`` of ``cells`` cells bear it out."""

    claim: str
    dataset: str
    hits: int
    cells: int

    @property
    def share(self) -> float | None:
        return self.hits / self.cells if self.cells else None


def _better(a: float | None, b: float | None, higher: bool, by: float = 0.0) -> bool | None:
    """Whether ``a`` beats ``b`` by more than ``by``; None when either is missing."""
    if a is None or b is None:
        return None
    return a - b > by if higher else b - a > by


def counts(value: Value, spread: Mapping[str, float] | None = None) -> list[Count]:
    """Claims 1 and 2 per dataset of both tables, counted on ``value``'s numbers over the
    cells each sentence covers: every noise level (the paper: "mp-pose outperforms the
    baseline", with and without noise; "baseline-mp is the worst"). With ``spread``
    (metric -> the host-to-host spread, :data:`lab.stats.HOST_SPREAD`) a cell counts only
    when its margin exceeds it: a win by more, a worst by more than the next worst."""
    out = []
    spread = spread or {}
    cells_of = [(k, m) for k in NOISE_LEVELS for m in METRICS]
    for formation, models in TABLE_I + TABLE_II:
        d = DATASET_LABELS[formation]
        wins = [_better(value(d, "mp-pose", k, key), value(d, "baseline", k, key), higher,
                        spread.get(key, 0.0))
                for k, (key, _, higher) in cells_of]
        out.append(Count("mp-pose beats baseline", d, sum(w is True for w in wins),
                         sum(w is not None for w in wins)))
        worst, cells = 0, 0
        for k in NOISE_LEVELS:
            for key, _, higher in METRICS:
                vals = {m: value(d, m, k, key) for m in models}
                if any(v is None for v in vals.values()):
                    continue
                cells += 1
                others = [v for m, v in vals.items() if m != "baseline-mp"]
                pick = min if higher else max
                worst += bool(_better(pick(others), vals["baseline-mp"], higher,
                                      spread.get(key, 0.0)))
        out.append(Count("baseline-mp is the worst method", d, worst, cells))
    return out


def overlap_gains(value: Value) -> dict[str, float | None]:
    """Claim 3: mean relative gain of mp-pose over mp over the 12 cells of circle and of
    rotation (positive: mp-pose better)."""
    gains: dict[str, float | None] = {}
    for formation in ("circle", "rotation"):
        d = DATASET_LABELS[formation]
        rel = []
        for k in NOISE_LEVELS:
            for key, _, higher in METRICS:
                a, b = value(d, "mp-pose", k, key), value(d, "mp", k, key)
                if a is not None and b is not None and b != 0:
                    rel.append((a - b) / abs(b) if higher else (b - a) / abs(b))
        gains[formation] = sum(rel) / len(rel) if rel else None
    return gains


#: Claim 3's two gains closer than this (1 percentage point) are a tie: about the seed spread
#: of one model's clean mIoU at the default scale (mp-pose 0.373 ± 0.005, 1.3 %; the baseline
#: 0.401 ± 0.002), and each gain is a difference of two such models.
GAIN_TIE = 0.01


def gains_tie(gains: Mapping[str, float | None]) -> bool:
    """Whether circle's and rotation's gains lie within :data:`GAIN_TIE` of each other.

    A tie puts the larger gain on neither side: a verdict that flips on a difference inside
    the seed spread would read as a finding (the 0.2.0 runs: -0.44 % against -0.45 % at the
    default scale, -6.3 % against -6.4 % at the quick one).
    """
    a, b = gains.get("circle"), gains.get("rotation")
    return a is not None and b is not None and abs(a - b) < GAIN_TIE


def overlap_follows(gains: Mapping[str, float | None],
                    overlap: Mapping[str, float | None]) -> bool | None:
    """Whether the larger gain is where the views overlap more; None when it cannot be told:
    a figure is missing, the overlaps are equal, or the gains tie (:func:`gains_tie`)."""
    values = (gains.get("circle"), gains.get("rotation"), overlap.get("circle"),
              overlap.get("rotation"))
    if None in values or gains_tie(gains):
        return None
    d_gain, d_overlap = values[0] - values[1], values[2] - values[3]
    if d_overlap == 0:
        return None
    return (d_overlap > 0) == (d_gain > 0)


def claims(value: Value, overlap: Mapping[str, float | None],
           spread: Mapping[str, float] | None = None, single_seed: bool = False) -> list[str]:
    """The counts as Markdown bullets: two per dataset, then claim 3. ``spread``: see
    :func:`counts`; ``single_seed`` marks every count as made on single-seed cells."""
    lines = []
    tail = " (single-seed cells)" if single_seed else ""
    beyond = " by more than the host spread" if spread else ""
    for c in counts(value, spread):
        lines.append(f"- {c.dataset}: {c.claim}{beyond} in {c.hits} of {c.cells} cells "
                     f"(0, 1 and 2 noisy cameras){tail}")
    gains = overlap_gains(value)
    parts = []
    for formation in ("circle", "rotation"):
        o, g = overlap.get(formation), gains[formation]
        parts.append(f"{DATASET_LABELS[formation]} (overlap "
                     f"{'n/a' if o is None else f'{100 * o:.1f}%'}): "
                     f"{gain_text(g)}")
    follows = overlap_follows(gains, overlap)
    verdict = "" if follows is None else (
        " -> the larger gain is where the views overlap " + ("more" if follows else "less"))
    if follows is None and None not in (*gains.values(), *overlap.values()):
        verdict = (" -> the gains lie within 1 point (a tie): no difference to compare"
                   if gains_tie(gains) else " -> the overlaps are equal: nothing to compare")
    lines.append("- mean relative gain of mp-pose over mp (all 12 cells): " + "; ".join(parts)
                 + verdict)
    return lines


def _word(ours: float | None, paper: float | None) -> str:
    if ours is None or not paper:
        return "cannot tell"
    ratio = ours / paper
    return "agrees" if ratio >= AGREE else "half agrees" if ratio > HALF else "disagrees"


def verdicts(ours: Value, paper: Value, ours_overlap: Mapping[str, float | None],
             paper_overlap: Mapping[str, float | None],
             spread: Mapping[str, float] | None = None,
             single_seed: bool = False) -> list[str]:
    """Per claim, ours against the paper's: **agrees** (our count reaches 75 % of the paper's
    in every dataset), **half agrees** (above 25 % in every dataset), **disagrees**; claim 3 by
    whether both put the larger gain on the same side (**cannot tell** when either's two
    gains lie within a point, :func:`gains_tie`). Written from the numbers alone, so a
    rerun rewrites it. ``spread`` and ``single_seed``: as for :func:`claims` (our counts
    only; the paper's are counted as printed).

    Returns:
        One Markdown bullet per claim, with our and the paper's counts.
    """
    mine, theirs = counts(ours, spread), counts(paper)
    mark = " (single-seed cells)" if single_seed else ""
    lines = []
    for claim in dict.fromkeys(c.claim for c in mine):
        pairs = [(a, b) for a, b in zip(mine, theirs, strict=True) if a.claim == claim]
        words = [_word(a.share, b.share) for a, b in pairs]
        order = ("cannot tell", "disagrees", "half agrees", "agrees")
        word = min(words, key=order.index)
        detail = "; ".join(f"{a.dataset.removeprefix('Industrial-')} {a.hits}/{a.cells} "
                           f"(paper {b.hits}/{b.cells})" for a, b in pairs)
        lines.append(f"- **{word[0].upper() + word[1:]}: {claim}**{mark}: {detail}")
    g_ours, g_paper = overlap_gains(ours), overlap_gains(paper)
    f_ours, f_paper = overlap_follows(g_ours, ours_overlap), overlap_follows(g_paper,
                                                                              paper_overlap)
    word = "cannot tell" if f_ours is None or f_paper is None else \
        "agrees" if f_ours == f_paper else "disagrees"
    tie = "; ours lie within 1 point, a tie" if gains_tie(g_ours) else ""
    ours_text = (f"{gain_text(g_ours['circle'])} on circle, "
                 f"{gain_text(g_ours['rotation'])} on rotation")
    paper_text = f"{gain_text(g_paper['circle'])}, {gain_text(g_paper['rotation'])}"
    lines.append(f"- **{word[0].upper() + word[1:]}: spatial encoding helps more where the "
                 f"views overlap more**: mp-pose over mp {ours_text} (paper {paper_text}){tie}")
    return lines
