"""What a margin must beat to count: the seeds' spread (a Welch test over the seeds) and the
host-to-host spread, measured once: the same command on another machine of the
same kind moves every figure.

:data:`HOST_SPREAD` is one sample: ``simgen experiment paper --quick --jobs 2`` at commit
e2d92c7 on a second 2-core x86-64 host (2026-12-24, ``results/second-host/
quick-results.json``) against the committed ``results/paper-quick/results.json``
(2026-12-22): the root mean square of the difference of each test figure between the two
hosts over the 17 runs x 4 columns (0, 1, 2 noisy cameras and the unseen harbour) that both
hold. It was measured at the quick scale only; other scales borrow it until they are
measured on two hosts.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence

#: Root mean square host-to-host difference of one test figure (the quick scale, one sample
#: of two hosts, 68 values per metric; see the module docstring). The seed-spread margin of
#: mp-pose over the baseline at 0 noisy cameras moved from -0.011 to +0.023 between them.
HOST_SPREAD: dict[str, float] = {"abs_rel": 0.0094, "sq_rel": 0.3652, "rmse": 0.9401,
                                 "miou": 0.0178}
HOST_SPREAD_SOURCE = ("one sample: the quick experiment at e2d92c7 on a second host "
                      "(2026-12-24, results/second-host/quick-results.json) "
                      "against results/paper-quick (2026-12-22), rms of 68 figures per metric")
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


def beyond(margin: float, metric: str, seed_noise: float = 0.0,
           p: float | None = None, seeds: bool = False) -> bool:
    """Whether a margin counts: larger than the host spread of ``metric`` and than
    ``seed_noise``, and, with ``seeds``, significant by the Welch test."""
    if abs(margin) <= max(HOST_SPREAD.get(metric, 0.0), seed_noise):
        return False
    return not seeds or (p is not None and p < ALPHA)
