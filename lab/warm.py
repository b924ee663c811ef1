"""The warm start: one network trained on every formation's training flights, from which every
run of a workspace starts (``simgen train --init``).

The paper's networks start from a MobileNetV2 trained on ImageNet; no such weights can be
fetched here, and a few hundred steps from random weights leave a small encoder far from
converged (the curves of the default-scale run of 2026-12-17 still rose at their last step). So
a workspace whose scale sets :attr:`~lab.scale.Scale.warm_start` first trains one ``baseline``
for that many steps on the clean training flights of all its formations (validated on their
clean validation flights), and every run then starts from that network's ``best.pt``: its
encoder, and its decoder with the heads (:attr:`~lab.scale.Scale.warm_start_parts`; a run of
another decoder, the decoder ablation's, takes the encoder only). Message passing starts fresh
in every run, so the methods differ in what they learn in their own steps. No test or
unseen-harbour frame is seen: the warm start trains and validates on the same flights the runs
do.

Measured on pose (2026-12-18, the cpu scale's runs on the datasets of that run, seed 0, clean
test flight): the baseline's test mIoU 0.176 from random weights, 0.375 from the warm start's
encoder; mp-pose's 0.172 from random weights, 0.254 from the encoder only, 0.377 from encoder
and decoder (Abs Rel 0.139 -> 0.135 -> 0.109).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from lab.runs import resumable, run_key
from lab.stages import Stages
from lab.tables import fmt
from lab.workspace import Workspace
from simgen.core.errors import UsageError

#: The warm start's folder under ``runs/``.
WARM_START = "warm-start"
#: Its marker, written last: the config key of the finished run.
MARKER = "warm-start.json"


def warm_start_config(ws: Workspace, formations: Sequence[str], device: str, progress: bool,
                      encoder_weights: str | None = None):
    """The :class:`~train.config.TrainConfig` of the warm start of ``ws``: ``baseline`` on
    the clean training flights of ``formations``, validated on their clean validation
    flights, ``ws.scale.warm_start`` steps, the scale's network and schedule."""
    from lab.scale import RunSpec

    train, val = [], []
    for formation in formations:
        split = ws.split_data(RunSpec(formation, "baseline"))
        train += split["train"]
        val += split["val"]
    scale = ws.scale
    return scale.train_config(train, "baseline", ws.root / "runs" / WARM_START, ws.seed,
                              device, progress, encoder_weights, val_data=val,
                              steps=scale.warm_start)


def ensure_warm_start(ws: Workspace, formations: Sequence[str], stages: Stages, device: str,
                      progress: bool, encoder_weights: str | None = None) -> Path | None:
    """Train the warm start of ``ws`` unless it is finished; returns its ``best.pt`` (None
    when the scale has no warm start).

    An interrupted warm start with the same config continues from its ``last.pt``.

    Raises:
        UsageError: a finished warm start of other settings is in the way.
    """
    if not ws.scale.warm_start:
        return None
    from train import api

    config = warm_start_config(ws, formations, device, progress, encoder_weights)
    out = Path(config.out)
    key = run_key(config.to_json())
    marker, best = out / MARKER, out / "best.pt"
    stages.begin(f"warm start: baseline on the clean training flights of "
                 f"{', '.join(formations)}, {ws.scale.warm_start} steps; every run takes its "
                 f"{ws.scale.warm_start_parts.replace('+', ' and ')} -> {out}")
    if marker.is_file():
        if json.loads(marker.read_text()) != key:
            raise UsageError(f"{out} holds a warm start of other settings; pass --force to "
                             "start the workspace over, or choose another --out")
        stages.say("  finished earlier; kept")
        return best
    resume = resumable(out, key)
    api.train(config.replace(resume=resume, force=not resume))
    from simgen.core.files import write_json_atomic

    write_json_atomic(marker, key)
    summary = warm_start_summary(ws, formations)
    stages.say(f"  done: best.pt of epoch {summary['epoch']}, validation mIoU "
               f"{fmt(summary['val_miou'])}, Abs Rel {fmt(summary['val_abs_rel'])}")
    return best


def warm_start_summary(ws: Workspace, formations: Sequence[str]) -> dict | None:
    """``results.json``'s record of the warm start: its steps, data, and the validation
    figures of the epoch whose ``best.pt`` started the runs (None without one)."""
    if not ws.scale.warm_start:
        return None
    out = ws.root / "runs" / WARM_START
    record = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    chosen = next((r for r in reversed(record) if r.get("best")), record[-1])
    config = json.loads((out / "config.json").read_text())
    return {"steps": ws.scale.warm_start, "model": config["model"],
            "data": [Path(d).name for d in config["data"]],
            "val_data": [Path(d).name for d in config.get("val_data") or ()],
            "checkpoint": f"runs/{WARM_START}/best.pt", "epoch": chosen["epoch"],
            "val_miou": chosen.get("val_miou"), "val_abs_rel": chosen.get("val_abs_rel"),
            "seconds": round(sum(r.get("seconds", 0.0) for r in record), 1)}


__all__ = ["MARKER", "WARM_START", "ensure_warm_start", "warm_start_config",
           "warm_start_summary"]
