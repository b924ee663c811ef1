"""What limits the default scale's networks: their validation curves at 800 and at 2400 steps.

Plots, for each run folder given, the training loss, the validation loss and the validation
mIoU against the optimiser step, and prints each run's best validation mIoU and last losses.
``results/paper-cpu/steps-probe.png`` was made with::

    python scripts/steps_probe.py --out results/paper-cpu/steps-probe.png \\
        EXP/runs/pose-baseline PROBE/pose-baseline-2400 \\
        EXP/runs/pose-mp-pose PROBE/pose-mp-pose-2400

where ``EXP`` is the ``simgen experiment paper`` workspace and the probes are ``simgen train``
runs of the same configuration (``EXP/runs/*/config.json``) with three times the epochs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def curves(run: Path) -> dict[str, list[float]]:
    """step, train_loss, val_loss and val_miou per epoch of one run folder."""
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()
            if line.strip()]
    config = json.loads((run / "config.json").read_text())
    per_epoch = config["steps_per_epoch"]
    return {"step": [r["epoch"] * per_epoch for r in rows],
            **{k: [r[k] for r in rows] for k in ("train_loss", "val_loss", "val_miou")}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    args = parser.parse_args()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for run in args.runs:
        c = curves(run)
        label = run.name
        for ax, key in zip(axes, ("train_loss", "val_loss", "val_miou"), strict=True):
            ax.plot(c["step"], c[key], label=label)
        best = max(c["val_miou"])
        at = c["step"][c["val_miou"].index(best)]
        print(f"{label}: {c['step'][-1]} steps, best val mIoU {best:.3f} (step {at}), last "
              f"train loss {c['train_loss'][-1]:.3f}, last val loss {c['val_loss'][-1]:.3f}")
    for ax, title in zip(axes, ("training loss", "validation loss", "validation mIoU"),
                         strict=True):
        ax.set_title(title)
        ax.set_xlabel("optimiser step")
        ax.grid(alpha=0.3)
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
