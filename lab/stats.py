"""What a margin must beat to count: the seeds' spread (a Welch test over the seeds) and the
host-to-host spread: the same command on another host moves every figure.

:data:`HOST_SPREADS` holds the spread per scale, as measured: the root mean square of the
difference of each test figure between two runs of one command on two hosts, over every run
and column (0, 1, 2 noisy cameras and the unseen harbour) that both hold. A scale not measured
borrows the quick scale's (:func:`host_spread` says so).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from lab.result import spec_from_json


@dataclass(frozen=True)
class HostSpread:
    """The host-to-host spread of one scale: metric -> rms difference of one test figure,
    where it was measured and from what."""

    values: Mapping[str, float]
    scale: str
    source: str
    #: the two results.json (paths in the repository) it is measured from
    #: (:func:`measure_host_spread`, ``scripts/host_spread.py``)
    files: tuple[str, str] = ("", "")

    def __getitem__(self, metric: str) -> float:
        return self.values[metric]

    def get(self, metric: str, default: float = 0.0) -> float:
        return self.values.get(metric, default)

    def borrowed_by(self, scale: str) -> bool:
        """Whether ``scale`` uses this spread without its own measurement."""
        return scale != self.scale

    def to_json(self) -> dict:
        return {"values": dict(self.values), "scale": self.scale, "source": self.source,
                "files": list(self.files)}


#: Measured host-to-host spreads. quick: ``simgen experiment paper --quick --jobs 2`` at
#: e2d92c7 on a second 2-core x86-64 host (2026-12-24, ``results/second-host/
#: quick-results.json``) against ``results/paper-quick`` (2026-12-22), 17 runs x 4 columns;
#: the seed-spread margin of mp-pose over the baseline at 0 noisy cameras moved from -0.011 to
#: +0.023 between them.
HOST_SPREADS: dict[str, HostSpread] = {
    "quick": HostSpread(
        {"abs_rel": 0.0094, "sq_rel": 0.3652, "rmse": 0.9401, "miou": 0.0178}, "quick",
        "one sample: the quick experiment at e2d92c7 on a second host (2026-12-24, "
        "results/second-host/quick-results.json) against results/paper-quick (2026-12-22), "
        "rms of 68 figures per metric",
        ("results/paper-quick/results.json", "results/second-host/quick-results.json")),
    "cpu": HostSpread(
        {"abs_rel": 0.0084, "sq_rel": 0.4713, "rmse": 0.7055, "miou": 0.009}, "cpu",
        "one sample: the default scale at 0fe41d4 on another VM of the same kind with an AVX2 "
        "host's CPU dispatch (numpy, ATen, oneDNN, MKL, OpenBLAS; 2026-12-24, "
        "results/avx2-dispatch/results.json) against results/paper-cpu at look revision 6 "
        "(df33f2e, 2026-12-24, results/avx2-dispatch/paper-cpu-rev6.json), rms of 108 figures "
        "per metric",
        ("results/avx2-dispatch/paper-cpu-rev6.json", "results/avx2-dispatch/results.json")),
}


def host_spread(scale: str) -> HostSpread:
    """The host-to-host spread a margin at ``scale`` must beat: its own where measured, else
    the quick scale's (see :meth:`HostSpread.borrowed_by`)."""
    return HOST_SPREADS.get(scale, HOST_SPREADS["quick"])


def host_spread_words(spread: HostSpread, scale: str) -> str:
    """Where the spread comes from, for a report at ``scale``."""
    if spread.borrowed_by(scale):
        return (f"{spread.source}; measured at the {spread.scale} scale, not yet at the "
                f"{scale} scale")
    return spread.source


#: The columns of a test figure a host spread is measured over.
SPREAD_COLUMNS: tuple[str, ...] = ("0", "1", "2", "unseen")
SPREAD_METRICS: tuple[str, ...] = ("abs_rel", "sq_rel", "rmse", "miou")


def measure_host_spread(a: Mapping, b: Mapping) -> dict[str, dict[str, float]]:
    """The host-to-host spread of two ``results.json`` of one command: per metric, the root
    mean square and the largest difference of each test figure over the runs both hold
    (:func:`lab.result.spec_from_json`) and the columns :data:`SPREAD_COLUMNS` both hold,
    and how many figures that is. Raises ValueError when they share no run."""
    runs_a = {spec_from_json(r): r["metrics"] for r in a["runs"]}
    runs_b = {spec_from_json(r): r["metrics"] for r in b["runs"]}
    shared = [k for k in runs_a if k in runs_b]
    if not shared:
        raise ValueError("the two results share no run (another experiment or plan?)")
    out = {}
    for metric in SPREAD_METRICS:
        diffs = [runs_a[k][c][metric] - runs_b[k][c][metric] for k in shared
                 for c in SPREAD_COLUMNS if c in runs_a[k] and c in runs_b[k]
                 and math.isfinite(runs_a[k][c].get(metric, math.nan))
                 and math.isfinite(runs_b[k][c].get(metric, math.nan))]
        if diffs:
            out[metric] = {"rms": math.sqrt(statistics.fmean(d * d for d in diffs)),
                           "max": max(abs(d) for d in diffs), "figures": len(diffs),
                           "runs": len(shared)}
    return out


#: A Welch test below this p is significant.
ALPHA = 0.05


def welch(a: Sequence[float], b: Sequence[float]) -> tuple[float, float | None]:
    """(mean(b) - mean(a), the two-sided Welch t-test's p), p None with fewer than two values
    on either side or no spread at all."""
    margin = statistics.fmean(b) - statistics.fmean(a)
    if len(a) < 2 or len(b) < 2:
        return margin, None
    from scipy import stats

    va, vb = statistics.variance(a), statistics.variance(b)
    if va + vb == 0:
        return margin, None
    p = float(stats.ttest_ind(b, a, equal_var=False).pvalue)
    return margin, None if math.isnan(p) else p


def p_text(p: float | None) -> str:
    return "p n/a" if p is None else f"p = {p:.3f}"


def beyond(margin: float, metric: str, host: Mapping[str, float] | HostSpread,
           seed_noise: float = 0.0, p: float | None = None, seeds: bool = False) -> bool:
    """Whether a margin counts: larger than the host spread ``host`` of ``metric`` and than
    ``seed_noise``, and, with ``seeds``, significant by the Welch test."""
    if abs(margin) <= max(host.get(metric, 0.0), seed_noise):
        return False
    return not seeds or (p is not None and p < ALPHA)
