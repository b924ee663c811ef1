"""Camera failures, beyond the paper: the Table I models (trained on noise, never on failures)
tested on the test flight with its first 1 and 2 cameras failed (``simgen corrupt
--corruptions failures``: blackout, frozen, occlusion, dropout drawn per image); a dropped
robot sends nothing and is not scored; figures per failure kind beside."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from lab.result import RunResult
from lab.scale import DATASET_LABELS, RunSpec
from lab.tables import markdown_table
from lab.workspace import Workspace, ensure_copy
from simgen.core.files import write_json_atomic
from simgen.core.shards import DATASET_JSON

#: The failed-camera counts tested, the formation and the models (Table I's).
FAILURE_LEVELS: tuple[int, ...] = (1, 2)
FAILURE_FORMATION = "pose"
FAILURE_MODELS: tuple[str, ...] = ("baseline", "mp", "mp-pose", "mp-att")


def failure_dataset(ws: Workspace, formation: str, failed: int) -> Path:
    """``data/<formation>-failed<k>``: the test flight (or the one trajectory) with its
    first k cameras failed."""
    return ws.root / "data" / f"{formation}-failed{failed}"


def ensure_failure_dataset(ws: Workspace, formation: str, failed: int,
                           progress: bool) -> tuple[Path, bool]:
    """The clean dataset with its first ``failed`` cameras failed in every frame (one of
    blackout, frozen, occlusion, dropout drawn per image, severity uniform 1..5), unless done.

    Returns:
        (directory, whether it was written now).
    """
    from simgen.corrupt import FAILURES, CorruptSettings

    settings = CorruptSettings(noisy=failed, corruptions=FAILURES, seed=ws.seed)
    return ensure_copy(ws.dataset(formation, 0), failure_dataset(ws, formation, failed),
                       settings, progress)


def failure_metrics(ws: Workspace, results: Mapping[RunSpec, RunResult], formation: str,
                    models: Sequence[str], device: str, progress: bool,
                    say: Callable[[str], None] = print,
                    levels: Sequence[int] = FAILURE_LEVELS) -> dict[str, dict[int, dict[str, Any]]]:
    """``evaluate`` of each model's ``best.pt`` on the test split of the failure datasets,
    cached in the run folder's ``failures.json`` (kept while the run and the datasets are the
    same).

    Returns:
        ``{model: {failed cameras: evaluate() result}}``.
    """

    from train import api

    out: dict[str, dict[int, dict[str, Any]]] = {}
    for model in models:
        spec = RunSpec(formation, model)
        if spec not in results:
            continue
        run = results[spec]
        cache = run.directory / "failures.json"
        key = {"run": run.config, "data": {
            str(k): json.loads((failure_dataset(ws, formation, k) / DATASET_JSON).read_text())
            ["shards"] for k in levels}}
        if cache.is_file():
            stored = json.loads(cache.read_text())
            if stored.get("key") == json.loads(json.dumps(key)):
                out[model] = {int(k): v for k, v in stored["metrics"].items()}
                say(f"  {model}: failures evaluated earlier; kept")
                continue
        metrics = {k: api.evaluate(run.directory / "best.pt", [failure_dataset(ws, formation, k)],
                                   split=ws.test_split, device=device, progress=progress)
                   for k in levels}
        write_json_atomic(cache, {"key": key, "metrics": {str(k): v for k, v in metrics.items()}})
        out[model] = metrics
    return out


def failure_tables(metrics: Mapping[str, Mapping[int, Mapping[str, Any]]],
                   formation: str, levels: Sequence[int] = FAILURE_LEVELS) -> str:
    """The failure table (the paper's layout, [k] = failed cameras; figures over the cameras
    that sent data) and, per failure kind, Abs Rel and mIoU of the failed cameras and of the
    healthy cameras of the frames with that failure (on the dataset of the most failed
    cameras)."""
    from simgen.corrupt import FAILURES

    label = DATASET_LABELS[formation]
    rows = [(label, m) for m in metrics]

    def value(dataset: str, method: str, failed: int, key: str) -> float | None:
        v = metrics.get(method, {}).get(failed, {}).get(key)
        return None if v is None or not math.isfinite(v) else float(v)

    def fmt(v: Any) -> str:
        return "n/a" if v is None or not math.isfinite(v) else f"{v:.4f}"

    head = ["method"] + [f"{kind} {what}" for kind in FAILURES
                         for what in ("Abs Rel↓ failed", "Abs Rel↓ others", "mIoU↑ others")]
    lines = ["| " + " | ".join(head) + " |", "|:--|" + "--:|" * (len(head) - 1)]
    for model, by_level in metrics.items():
        kinds = by_level.get(max(levels), {}).get("by_kind", {})
        cells = []
        for kind in FAILURES:
            k = kinds.get(kind, {})
            cells += [fmt(k.get("cameras", {}).get("abs_rel")),
                      fmt(k.get("others", {}).get("abs_rel")),
                      fmt(k.get("others", {}).get("miou"))]
        lines.append("| " + " | ".join([model, *cells]) + " |")
    return (markdown_table(rows, value, noise_levels=levels) + "\n"
            f"Per failure kind, {max(levels)} failed camera(s) ('failed': the cameras "
            "with that failure, n/a for dropout, whose robot sends nothing and is not scored; "
            "'others': the healthy cameras of the frames it hit):\n\n" + "\n".join(lines) + "\n")

