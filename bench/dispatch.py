"""The cost of pinning numpy's CPU dispatch (simgen.core.dispatch), and what it changes.

The ``simgen`` command disables numpy's AVX-512 dispatch targets before numpy is imported, so
an AVX-512 host computes numpy's maths as an AVX2 host does. This bench runs the same work
with that pin (``pinned``) and with this host's own dispatch (``own``, every target numpy has:
the ceiling), each stage in a fresh process, the two alternated ``--rounds`` times:

- ``build``: the harbour model from an empty cache (textures, normal and roughness maps, sky);
- ``render``: ``--frames`` Filament frames at ``--height`` x ``--width`` (the model read from
  the cache the build left);
- ``corrupt``: the render's first 2 cameras corrupted (the paper's six corruptions);
- ``train``: ``--steps`` steps of mp-pose on the corrupted copy (the default scale's width-0.5
  network at 64 feature channels), then its evaluation on the clean render.

It prints seconds per stage (median of the rounds) for both, the pinned/own ratio, and which
arrays of the first round's datasets differ between the two (``simgen info --compare``);
the figures as one JSON object on the last line. On a host without AVX-512 both arms are the
same dispatch.

Usage: python bench/dispatch.py [--rounds 2] [--frames 8] [--height 128] [--width 160]
[--steps 10]; ``--tiny`` for CI's smoke run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# bench/train.py would shadow the trainer package `train` (this folder is sys.path[0])
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

REPO = Path(__file__).resolve().parents[1]
STAGES = ("build", "render", "corrupt", "train")
#: arm -> the value of NPY_DISABLE_CPU_FEATURES its processes start with
ARMS = {"pinned": None, "own": ""}  # None: the pin's (simgen.core.dispatch.AVX512_TARGETS)


def child(stage: str, root: Path, frames: int, height: int, width: int, steps: int) -> dict:
    """One stage in this (fresh) process; returns its seconds and numpy's dispatch."""
    from simgen.core.dispatch import numpy_dispatch
    from simgen.formations import FormationConfig
    from simgen.render import RenderPlan, build_model, render_dataset
    from simgen.render.backend import select_gl_backend

    select_gl_backend()
    plan = RenderPlan(FormationConfig(frames=frames, height=height, width=width),
                      frames_per_shard=frames, out=root / "clean", renderer="filament")
    t0 = time.perf_counter()
    if stage == "build":
        build_model(plan)
    elif stage == "render":
        render_dataset(plan, workers=1, progress=False)
    elif stage == "corrupt":
        from simgen.corrupt import CorruptSettings, corrupt_dataset

        corrupt_dataset(root / "clean", root / "noisy2", CorruptSettings(noisy=2, seed=0),
                        workers=1, force=True, progress=False)
    elif stage == "train":
        from train.api import TrainConfig, evaluate, train

        run = train(TrainConfig(
            data=(str(root / "noisy2"),), val_data=(str(root / "clean"),), model="mp-pose",
            out=str(root / "run"), epochs=1, steps_per_epoch=steps, batch_size=2,
            width_mult=0.5, feature_channels=64, device="cpu", progress=False, force=True))
        evaluate(Path(run) / "best.pt", [root / "clean"], device="cpu")
    return {"seconds": time.perf_counter() - t0, "dispatch": numpy_dispatch()}


def run_stage(stage: str, arm: str, root: Path, args: argparse.Namespace) -> dict:
    """``stage`` in a fresh interpreter started with ``arm``'s dispatch."""
    from simgen.core.dispatch import AVX512_TARGETS, DISPATCH_ENV

    value = ARMS[arm]
    env = {**os.environ, DISPATCH_ENV: AVX512_TARGETS if value is None else value,
           "SIMGEN_CACHE": str(root / "cache"), "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", stage, "--root", str(root),
           "--frames", str(args.frames), "--height", str(args.height), "--width",
           str(args.width), "--steps", str(args.steps)]
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=3600)
    if done.returncode != 0:
        raise SystemExit(f"bench/dispatch.py: {stage} ({arm}) failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def differences(a: Path, b: Path) -> dict[str, dict]:
    """The arrays that differ between the two arms' datasets, with how much."""
    from simgen.core.checks.audit import compare

    out = {}
    for name in ("clean", "noisy2"):
        result = compare(a / name, b / name)
        out[name] = {k: {"differing_values": d.differing, "max_abs": d.max_abs,
                         "psnr": None if d.psnr is None else round(d.psnr, 1)}
                     for k, d in result.arrays.items() if not d.same}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--height", type=int, default=128)
    parser.add_argument("--width", type=int, default=160)
    parser.add_argument("--steps", type=int, default=10, help="training steps")
    parser.add_argument("--tiny", action="store_true", help="1 round of 2 frames at 32 x 48")
    parser.add_argument("--child", choices=STAGES, help=argparse.SUPPRESS)
    parser.add_argument("--root", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.root, args.frames, args.height, args.width,
                               args.steps)))
        return
    if args.tiny:
        args.rounds, args.frames, args.height, args.width, args.steps = 1, 2, 32, 48, 1

    seconds: dict[str, dict[str, list[float]]] = {a: {s: [] for s in STAGES} for a in ARMS}
    dispatch: dict[str, list[str]] = {}
    with tempfile.TemporaryDirectory(prefix="simgen-dispatch-") as tmp:
        for r in range(args.rounds):
            for arm in (ARMS if r % 2 == 0 else reversed(ARMS)):
                root = Path(tmp) / f"{arm}-{r}"
                for stage in STAGES:
                    got = run_stage(stage, arm, root, args)
                    seconds[arm][stage].append(got["seconds"])
                    dispatch[arm] = got["dispatch"]
                    print(f"round {r + 1} {arm:>6} {stage:<8} {got['seconds']:7.2f} s",
                          file=sys.stderr)
        differ = differences(Path(tmp) / "pinned-0", Path(tmp) / "own-0")

    median = {a: {s: statistics.median(v) for s, v in st.items()} for a, st in seconds.items()}
    print(f"\nnumpy dispatch: pinned {dispatch['pinned']}, own {dispatch['own']}")
    print(f"{'stage':<9}{'pinned s':>10}{'own s':>10}{'pinned/own':>12}")
    for s in STAGES:
        p, o = median["pinned"][s], median["own"][s]
        print(f"{s:<9}{p:>10.2f}{o:>10.2f}{p / o:>12.3f}")
    for name, arrays in differ.items():
        print(f"{name}: " + (", ".join(f"{k} in {v['differing_values']} values (max "
                                       f"{v['max_abs']}, PSNR {v['psnr']} dB)"
                                       for k, v in arrays.items()) or "the same bytes"))
    print(json.dumps({
        "machine": platform.processor() or platform.machine(), "rounds": args.rounds,
        "frames": args.frames, "height": args.height, "width": args.width, "steps": args.steps,
        "dispatch": dispatch,
        "seconds": {a: {s: [round(x, 3) for x in v] for s, v in st.items()}
                    for a, st in seconds.items()},
        "pinned_to_own": {s: round(median["pinned"][s] / median["own"][s], 3) for s in STAGES},
        "differences": differ}))


if __name__ == "__main__":
    main()
