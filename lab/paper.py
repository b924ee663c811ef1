"""The paper's numbers: the rows of its Tables I and II and their values (Zhou et al., RA-L
2022, Sec. V, Industrial datasets), and its overlap ratios, behind one accessor."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from lab.scale import DATASET_LABELS, NOISE_LEVELS
from lab.tables import METRICS
from simgen.overlap import PAPER_OVERLAP_RATIO  # noqa: F401 (the paper's overlap ratios, Sec. V-A)

#: Rows of the paper's tables, in its order.
TABLE_I: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("pose", ("baseline", "baseline-mp", "mp-pose", "mp-att", "mp")),
)
TABLE_II: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("circle", ("baseline", "baseline-mp", "mp-pose", "mp")),
    ("rotation", ("baseline", "baseline-mp", "mp-pose", "mp")),
)

#: The paper's numbers (Tables I and II, Industrial datasets): per noise level 0, 1, 2 the
#: values Abs Rel, Sq Rel, RMSE, mIoU.
PAPER: dict[tuple[str, str], tuple[float, ...]] = {
    ("pose", "baseline"): (0.1290, 0.5918, 3.8945, 0.7718, 0.2184, 3.9593, 13.6328, 0.6853,
                           0.3085, 7.5872, 19.8783, 0.6000),
    ("pose", "baseline-mp"): (0.3515, 3.9684, 10.5106, 0.5096, 0.3793, 5.0247, 12.7207, 0.4903,
                              0.4147, 6.5149, 15.8023, 0.4654),
    ("pose", "mp-pose"): (0.1174, 0.5608, 3.7336, 0.7808, 0.1251, 0.6564, 4.1251, 0.7446,
                          0.1277, 0.6276, 4.1556, 0.7436),
    ("pose", "mp-att"): (0.1214, 0.5817, 3.7995, 0.7800, 0.1287, 0.5881, 4.1064, 0.7681,
                         0.1385, 0.6551, 4.2095, 0.7403),
    ("pose", "mp"): (0.1262, 0.6032, 3.8019, 0.7791, 0.1294, 0.6322, 4.1794, 0.7469,
                     0.1317, 0.6360, 4.2854, 0.7380),
    ("circle", "baseline"): (0.0596, 0.0995, 0.7935, 0.7623, 0.1741, 0.4763, 1.9639, 0.6895,
                             0.2941, 0.8912, 2.7556, 0.6144),
    ("circle", "baseline-mp"): (0.4376, 1.4737, 2.4441, 0.5397, 0.5530, 2.4935, 2.7593, 0.5132,
                                0.7293, 4.1689, 3.3767, 0.4886),
    ("circle", "mp-pose"): (0.0576, 0.0930, 0.7880, 0.7662, 0.0827, 0.1359, 0.8923, 0.7362,
                            0.1269, 0.2934, 0.9288, 0.7340),
    ("circle", "mp"): (0.0582, 0.0914, 0.7939, 0.7597, 0.0851, 0.1564, 0.9111, 0.7355,
                       0.1314, 0.2714, 0.9415, 0.7220),
    ("rotation", "baseline"): (0.1107, 0.1340, 0.7338, 0.7631, 0.3182, 0.5354, 1.5238, 0.7107,
                               0.4531, 0.8693, 2.0525, 0.6618),
    ("rotation", "baseline-mp"): (0.4761, 0.8329, 1.8128, 0.6524, 0.7458, 1.3347, 2.0131,
                                  0.6259, 1.1000, 2.0564, 2.3251, 0.5985),
    ("rotation", "mp-pose"): (0.1173, 0.1259, 0.7295, 0.7657, 0.2228, 0.4834, 0.9540, 0.7387,
                              0.2277, 0.2918, 1.0274, 0.7276),
    ("rotation", "mp"): (0.1157, 0.1349, 0.7432, 0.7639, 0.2115, 0.2893, 0.9812, 0.7368,
                         0.2307, 0.2706, 1.0404, 0.7212),
}


def paper_value(dataset: str, method: str, noisy: int | str, key: str) -> float | None:
    """The paper's number of (dataset label, method, noisy cameras, metric key); None where
    the paper has none (an unseen-harbour column, a method it did not run)."""
    formation = {v: k for k, v in DATASET_LABELS.items()}.get(dataset, dataset)
    row = PAPER.get((formation, method))
    if row is None or noisy not in NOISE_LEVELS:
        return None
    keys = [k for k, _, _ in METRICS]
    return row[NOISE_LEVELS.index(noisy) * len(keys) + keys.index(key)]


def table_rows(table: Sequence[tuple[str, Sequence[str]]]) -> list[tuple[str, str]]:
    """(dataset label, method) of every row of a table."""
    return [(DATASET_LABELS[f], m) for f, models in table for m in models]


def paper_json() -> dict[str, Any]:
    """The paper's numbers as ``{"<formation>/<model>": {"<k>": {metric: value}}}``."""
    keys = [key for key, _, _ in METRICS]
    return {f"{f}/{m}": {str(k): dict(zip(keys, v[4 * i:4 * i + 4], strict=True))
                         for i, k in enumerate(NOISE_LEVELS)}
            for (f, m), v in PAPER.items()}
