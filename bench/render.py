"""Render throughput and memory of ``simgen render``, both renderers side by side in one run
(prints one JSON object on its last line).

A frame is all cameras x (RGB + depth + segmentation). Per renderer (``classic``: MuJoCo's
OpenGL on llvmpipe; ``filament``: the physically based look on Vulkan/lavapipe), on one
compiled model:

- ``bare_fps``: the renderer alone (its ``render(data)`` per frame: every pass and read-back,
  depth and id decoding), no writing: the ceiling of the pipeline;
- ``fps_1``: the whole pipeline in one process (mocap update, render, compressed HDF5 writing,
  and for Filament its fresh renderer per shard), model build excluded, one F-frame shard;
- ``setup_s``: what a new shard costs before its frames where nothing hides it
  (``start_shard``: for Filament a fresh context and model upload, then its first frame's
  extra time over a steady frame: the pipelines, texture uploads), median of ``ROUNDS``;
  ``frame_s``: a steady frame of the renderer alone (``1 / bare_fps``);
- ``fps_1_shard4``: the same pipeline in 4-frame shards (so a setup every 4 frames; each shard
  told the next, as ``simgen render`` does, so Filament opens the next shard's renderer and
  draws its first frame in a thread of its own meanwhile: :class:`simgen.render.FrameSource`);
- ``build_s``: the model build (the harbour's textures, maps and sky) from an empty cache,
  its write to the cache included; ``cached_build_s``: the same model read back from the
  cache (:mod:`simgen.render.model_cache`), as every later process gets it;
- ``overhead``: ``bare_fps / fps_1 - 1``, median of alternating rounds;
- ``fps_1_one_thread``: the pipeline in a process with one llvmpipe/lavapipe thread, as each
  worker runs;
- ``fps_2``: ``--workers 2`` through ``render_dataset``, steady state (a 3F-frame run minus an
  F-frame run); ``speedup_2 = fps_2 / fps_1`` and ``speedup_2_per_process = fps_2 /
  fps_1_one_thread``;
- ``rss_mb_2_shards`` / ``rss_mb_10_shards``: peak resident memory of ``simgen render`` for
  2 and 10 shards of 4 frames (8 and 40 frames). The classic renderer is made once; Filament
  makes a fresh renderer per shard and frees the last (with the next one open ahead: two
  contexts at once while a shard is drawn). Both are flat on lavapipe of Mesa 25.0
  (the pinned driver). An older lavapipe (Mesa 22.3) compiles the ambient-occlusion pass anew
  for every lit view and never frees it (~7.5 MB a frame of five cameras); there a process
  renders at most ``frames_per_process()`` frames (20, rounded up to whole shards) and is then
  replaced (``bench/soak.py`` samples memory shard by shard).

``filament_over_classic`` is the time per frame of Filament's pipeline over classic's, both
measured in this run (target <= 3); ``filament_over_classic_shard4`` the same in 4-frame
shards (target <= 3.5).

With ``--instances`` (or ``--instances-only``, which skips the rest), per renderer also
``instances_fps_1``: the same pipeline with ``--instances`` (instance maps, object table,
2-D boxes), alternated with the plain pipeline in the same rounds, and ``instances_cost``:
its extra time per frame over the plain pipeline's (target <= 0.30).

With ``--sensor`` (or ``--sensor-only``, which skips the rest), per renderer also the camera's
sensor stage (:mod:`simgen.render.sensor`, its defaults, and with ``--jpeg-quality 95``) on
the very frames the bare renderer draws, in the same rounds: ``sensor_bare_frame_s`` (the
renderer alone), ``sensor_s`` and ``sensor_jpeg95_s`` (seconds a frame of all cameras), and
``sensor_cost`` / ``sensor_jpeg95_cost``, their share of the bare frame.

With ``--lens`` (or ``--lens-only``, which skips the rest), per renderer also the lenses'
cost (:mod:`simgen.render.distort`) on the ``--camera drone`` camera, in alternating rounds:
``lens_pinhole_frame_s`` (its pinhole: the renderer alone, seconds a frame of all cameras)
and per lens (``drone``: the camera's Brown-Conrady preset; ``fisheye``: ``0.02 -0.01 0 0``)
``lens_<name>_source_s`` (the wider source pinhole drawn), ``lens_<name>_remap_s`` (its
resampling, every channel) and ``lens_<name>_cost``, their extra time over the pinhole's
frame.

With ``--baseline TREE`` (a checkout of another version, e.g. ``git worktree add
../simgen-main main``), per renderer also ``baseline_bare_fps`` and ``look_cost``: the bare
renderer of that tree against this one's, each in a fresh process (model build excluded),
alternated over ROUNDS rounds; ``look_cost`` is this tree's extra CPU time per frame (every
thread of the renderer's process; robust on a loaded machine), ``look_cost_wall`` the same
from wall time (target <= 0.15 for a change of the look). ``--baseline-only`` skips the rest.

Usage: ``python bench/render.py [--frames 40] [--height 240] [--width 320]
[--renderers filament,classic] [--instances | --instances-only] [--sensor | --sensor-only]
[--lens | --lens-only]
[--baseline TREE [--baseline-only]]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from simgen.render.backend import select_gl_backend  # noqa: E402

select_gl_backend()  # before anything imports mujoco

import numpy as np  # noqa: E402
from checkout import checkout_problem  # noqa: E402

from simgen.formations import FormationConfig  # noqa: E402
from simgen.render import FrameSource, RenderPlan, render_dataset, render_shard  # noqa: E402

#: Alternating rounds of the bare renderer and the full pipeline; figures are their medians.
ROUNDS = 3


def bare_fps(source: FrameSource, frames: int) -> float:
    """Frames/s of the renderer alone on ``source``'s model (no writing)."""
    t0 = time.perf_counter()
    for f in range(frames):
        source.set_frame(f)
        source.renderer.render(source.data)
    return frames / (time.perf_counter() - t0)


def pipeline_fps(source: FrameSource, frames: int) -> float:
    """Frames/s of the full pipeline (render, decode, write) on ``source``."""
    source.plan.out.mkdir(parents=True, exist_ok=True)
    if source.plan.renderer == "filament":
        source.close()  # as in a real run: every shard starts with a fresh Filament renderer
    t0 = time.perf_counter()
    n = source.plan.num_shards
    for i in range(n):  # as simgen render: each shard told the next (short ones open it ahead)
        render_shard(source, i, then=i + 1 if i + 1 < n else None)
    return frames / (time.perf_counter() - t0)


def setup_s(source: FrameSource) -> float:
    """Seconds a new shard costs before its frames: ``start_shard`` (Filament: a fresh
    renderer) and its first frame's extra time over the next, median of ``ROUNDS``."""
    costs = []
    for k in range(1, ROUNDS + 1):
        t0 = time.perf_counter()
        source.start_shard(k)  # an index other than the current one: a new shard
        source.set_frame(0)
        source.renderer.render(source.data)
        t1 = time.perf_counter()
        source.set_frame(1)
        source.renderer.render(source.data)
        costs.append((t1 - t0) - (time.perf_counter() - t1))
    source.start_shard(0)
    return float(np.median(costs))


def one_thread_fps(renderer: str, frames: int, height: int, width: int, out: Path) -> float:
    """Pipeline frames/s of a fresh process with one rasteriser thread (a worker's setting)."""
    code = (
        "import sys; sys.path.insert(0, 'bench'); from pathlib import Path; "
        "from render import pipeline_fps, FrameSource, RenderPlan, FormationConfig; "
        f"plan = RenderPlan(FormationConfig(frames={frames}, height={height}, width={width}), "
        f"{frames}, Path({str(out)!r}), renderer={renderer!r}); s = FrameSource(plan); "
        f"print(pipeline_fps(s, {frames}))"
    )
    env = {**os.environ, "LP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                          text=True, cwd=Path(__file__).resolve().parent.parent, env=env)
    return float(done.stdout.split()[-1])


def peak_rss_mb(renderer: str, shards: int, height: int, width: int, out: Path) -> float:
    """Peak RSS (MB) of one ``simgen render`` process of ``shards`` 4-frame shards (measured
    by a fresh parent)."""
    cmd = [sys.executable, "-m", "simgen", "render", "--frames", str(4 * shards), "--height",
           str(height), "--width", str(width), "--frames-per-shard", "4", "--out", str(out),
           "--no-progress", "--renderer", renderer]
    probe = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
             "capture_output=True); print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    done = subprocess.run([sys.executable, "-c", probe, *cmd], check=True, capture_output=True,
                          text=True)
    return int(done.stdout.split()[-1]) / 1024


def measure_instances(renderer: str, f: int, height: int, width: int, tmp: Path) -> dict:
    """The pipeline with and without ``--instances``, alternated on one cached model."""
    config = FormationConfig(frames=f, height=height, width=width)
    plain = FrameSource(RenderPlan(config, frames_per_shard=f, out=tmp / f"{renderer}-plain",
                                   renderer=renderer))
    labelled = FrameSource(RenderPlan(config, frames_per_shard=f, out=tmp / f"{renderer}-inst",
                                      renderer=renderer, instances=True))
    for source in (plain, labelled):  # warm-up
        bare_fps(source, 2)
    without, with_ = [], []
    for _ in range(ROUNDS):
        for source, out in ((plain, without), (labelled, with_)):
            if source.renderer is None:
                source.start_shard(0)
            out.append(pipeline_fps(source, f))
            (source.plan.out / "shard-00000.h5").unlink()
    plain.close()
    labelled.close()
    fps, fps_inst = float(np.median(without)), float(np.median(with_))
    return {"plain_fps_1": round(fps, 2), "instances_fps_1": round(fps_inst, 2),
            "instances_cost": round(float(np.median(np.array(without) / np.array(with_))) - 1,
                                    3),
            "rounds_plain_fps": [round(x, 2) for x in without],
            "rounds_instances_fps": [round(x, 2) for x in with_]}


def measure_sensor(renderer: str, f: int, height: int, width: int, tmp: Path) -> dict:
    """The bare renderer's frames and the sensor stage on each of them, timed apart."""
    from simgen.render.sensor import SensorConfig, SensorStage

    config = FormationConfig(frames=f, height=height, width=width)
    source = FrameSource(RenderPlan(config, frames_per_shard=f, out=tmp / f"{renderer}-sensor",
                                    renderer=renderer))
    stages = {"sensor": SensorStage(SensorConfig(sensor="on"), seed=0),
              "sensor_jpeg95": SensorStage(SensorConfig(sensor="on", jpeg_quality=95), seed=0)}
    bare_fps(source, 2)  # warm-up
    rounds: dict[str, list[float]] = {"bare": [], **{k: [] for k in stages}}
    for _ in range(ROUNDS):
        spent = dict.fromkeys(rounds, 0.0)
        for g in range(f):
            source.set_frame(g)
            t0 = time.perf_counter()
            rgb, _, _ = source.renderer.render(source.data)
            spent["bare"] += time.perf_counter() - t0
            for name, stage in stages.items():
                t0 = time.perf_counter()
                stage(rgb, g)
                spent[name] += time.perf_counter() - t0
        for name, total in spent.items():
            rounds[name].append(total / f)
    source.close()
    med = {name: float(np.median(v)) for name, v in rounds.items()}
    out = {"sensor_bare_frame_s": round(med["bare"], 4)}
    for name in stages:
        out[f"{name}_s"] = round(med[name], 4)
        out[f"{name}_cost"] = round(float(np.median(np.array(rounds[name])
                                                     / np.array(rounds["bare"]))), 3)
    return out


#: The lenses ``--lens`` times beside the drone camera's pinhole.
BENCH_LENSES = {"drone": None, "fisheye": ("fisheye", (0.02, -0.01, 0.0, 0.0))}


def measure_lens(renderer: str, f: int, height: int, width: int, tmp: Path) -> dict:
    """The drone camera's pinhole frame, and each lens's source render and remap, timed
    apart in alternating rounds (model builds and the renderers' first frames excluded)."""
    config = FormationConfig(frames=f, height=height, width=width)
    sources = {}
    for name, lens in {"pinhole": ("pinhole", ()), **BENCH_LENSES}.items():
        kw = {} if lens is None else {"lens": lens[0], "distortion": lens[1]}
        sources[name] = FrameSource(RenderPlan(config, frames_per_shard=f, camera="drone",
                                               out=tmp / f"{renderer}-lens-{name}",
                                               renderer=renderer, **kw))
    rounds: dict[str, list[float]] = {"pinhole": []}
    for name in BENCH_LENSES:
        rounds[f"{name}_source"], rounds[f"{name}_remap"] = [], []
    for source in sources.values():
        bare_fps(source, 2)  # warm-up
    for _ in range(ROUNDS):
        for name, source in sources.items():
            render = remap = 0.0
            for g in range(f):
                source.set_frame(g)
                t0 = time.perf_counter()
                frame = source.renderer.render(source.data)
                t1 = time.perf_counter()
                if source.lens_map is not None:
                    source.lens_map(*frame)
                render, remap = render + t1 - t0, remap + time.perf_counter() - t1
            if name == "pinhole":
                rounds["pinhole"].append(render / f)
            else:
                rounds[f"{name}_source"].append(render / f)
                rounds[f"{name}_remap"].append(remap / f)
    for source in sources.values():
        source.close()
    med = {name: float(np.median(v)) for name, v in rounds.items()}
    out: dict = {"lens_pinhole_frame_s": round(med["pinhole"], 4)}
    for name in BENCH_LENSES:
        shape = sources[name].render_size
        out[f"lens_{name}_source_px"] = f"{shape[0]}x{shape[1]}"
        out[f"lens_{name}_source_s"] = round(med[f"{name}_source"], 4)
        out[f"lens_{name}_remap_s"] = round(med[f"{name}_remap"], 4)
        out[f"lens_{name}_cost"] = round(
            (med[f"{name}_source"] + med[f"{name}_remap"]) / med["pinhole"] - 1, 3)
    return out


def tree_bare_fps(tree: Path, renderer: str, frames: int, height: int, width: int
                  ) -> tuple[float, float]:
    """(Bare-renderer frames/s, CPU seconds per frame) of the simgen in ``tree``, in a fresh
    process. CPU time counts every thread of the process (llvmpipe's and lavapipe's
    rasteriser threads included), so on a loaded machine it moves far less than wall time."""
    code = "\n".join([
        "import time",
        "from pathlib import Path",
        "from simgen.render.backend import select_gl_backend",
        "select_gl_backend()",
        "from simgen.formations import FormationConfig",
        "from simgen.render import FrameSource, RenderPlan",
        f"plan = RenderPlan(FormationConfig(frames={frames}, height={height}, width={width}), "
        f"{frames}, Path('unused'), renderer={renderer!r})",
        "s = FrameSource(plan)",
        "def run(n):",
        "    for f in range(n):",
        "        s.set_frame(f)",
        "        s.renderer.render(s.data)",
        "run(2)",
        "t0, c0 = time.perf_counter(), time.process_time()",
        f"run({frames})",
        f"print({frames} / (time.perf_counter() - t0), (time.process_time() - c0) / {frames})",
        "s.close()",
    ])
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                          text=True, cwd=tree, env=env)
    fps, cpu = done.stdout.split()[-2:]
    return float(fps), float(cpu)


def measure_baseline(renderer: str, f: int, height: int, width: int, baseline: Path) -> dict:
    """This tree's bare renderer against ``baseline``'s, alternated in fresh processes:
    ``look_cost`` from CPU seconds per frame, ``look_cost_wall`` from frames/s."""
    here = Path(__file__).resolve().parent.parent
    before, after = [], []
    for _ in range(ROUNDS):
        before.append(tree_bare_fps(baseline, renderer, f, height, width))
        after.append(tree_bare_fps(here, renderer, f, height, width))
    b, a = np.array(before), np.array(after)  # (rounds, 2): fps, CPU s per frame
    return {"baseline_bare_fps": round(float(np.median(b[:, 0])), 2),
            "this_bare_fps": round(float(np.median(a[:, 0])), 2),
            "baseline_cpu_s_per_frame": round(float(np.median(b[:, 1])), 3),
            "this_cpu_s_per_frame": round(float(np.median(a[:, 1])), 3),
            "look_cost": round(float(np.median(a[:, 1] / b[:, 1])) - 1, 3),
            "look_cost_wall": round(float(np.median(b[:, 0] / a[:, 0])) - 1, 3),
            "rounds_baseline": [[round(x, 3) for x in r] for r in before],
            "rounds_this": [[round(x, 3) for x in r] for r in after]}


def measure(renderer: str, f: int, height: int, width: int, tmp: Path) -> dict:
    """Every figure of one renderer."""
    config = FormationConfig(frames=f, height=height, width=width)
    plan = RenderPlan(config, frames_per_shard=f, out=tmp / f"{renderer}-one", renderer=renderer)
    # The model: built (the bench's own empty cache), then read back as the next process
    # would read it (simgen.render.model_cache).
    from simgen.render import build_model
    from simgen.render import shard as shard_module

    shard_module._compiled.cache_clear()
    t0 = time.perf_counter()
    build_model(plan)
    build_s = time.perf_counter() - t0
    shard_module._compiled.cache_clear()
    t0 = time.perf_counter()
    build_model(plan)
    cached_build_s = time.perf_counter() - t0
    source = FrameSource(plan)
    bare_fps(source, 2)  # warm-up (Filament compiles its pipelines on the first frames)
    setup = setup_s(source)
    small = FrameSource(RenderPlan(config, frames_per_shard=4, out=tmp / f"{renderer}-four",
                                   renderer=renderer))  # the same cached model
    bares, pipes, pipes4 = [], [], []
    for _ in range(ROUNDS):  # alternated, so that a change in machine load hits both alike
        if source.renderer is None:
            source.start_shard(0)
        bares.append(bare_fps(source, f))
        pipes.append(pipeline_fps(source, f))
        (plan.out / "shard-00000.h5").unlink()
        pipes4.append(pipeline_fps(small, f))
        for shard in small.plan.out.glob("shard-*.h5"):
            shard.unlink()
    source.close()
    small.close()
    fps_1 = float(np.median(pipes))
    one_thread = one_thread_fps(renderer, f, height, width, tmp / f"{renderer}-lp1")
    seconds = {}
    for frames in (f, 3 * f):  # steady state: start-up and model builds cancel
        cfg = FormationConfig(frames=frames, height=height, width=width)
        plan2 = RenderPlan(cfg, frames_per_shard=max(1, f // 4),
                           out=tmp / f"{renderer}-two{frames}", renderer=renderer)
        t0 = time.perf_counter()
        render_dataset(plan2, workers=2, progress=False)
        seconds[frames] = time.perf_counter() - t0
    fps_2 = 2 * f / max(1e-9, seconds[3 * f] - seconds[f])
    return {
        "build_s": round(build_s, 2), "cached_build_s": round(cached_build_s, 2),
        "bare_fps": round(float(np.median(bares)), 2),
        "frame_s": round(1 / float(np.median(bares)), 3), "setup_s": round(setup, 3),
        "fps_1": round(fps_1, 2), "fps_1_shard4": round(float(np.median(pipes4)), 2),
        "overhead": round(float(np.median(np.array(bares) / np.array(pipes))) - 1, 3),
        "fps_1_one_thread": round(one_thread, 2), "fps_2": round(fps_2, 2),
        "speedup_2": round(fps_2 / fps_1, 2),
        "speedup_2_per_process": round(fps_2 / one_thread, 2),
        "rss_mb_2_shards": round(peak_rss_mb(renderer, 2, height, width, tmp / f"{renderer}-r2"),
                                 1),
        "rss_mb_10_shards": round(peak_rss_mb(renderer, 10, height, width,
                                              tmp / f"{renderer}-r10"), 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--renderers", default="filament,classic")
    parser.add_argument("--instances", action="store_true",
                        help="also measure the pipeline with --instances")
    parser.add_argument("--instances-only", action="store_true",
                        help="only the --instances figures")
    parser.add_argument("--sensor", action="store_true",
                        help="also time the sensor stage beside the bare renderer's frames")
    parser.add_argument("--sensor-only", action="store_true",
                        help="only the --sensor figures")
    parser.add_argument("--lens", action="store_true",
                        help="also time the lenses (source render + remap) beside the pinhole")
    parser.add_argument("--lens-only", action="store_true", help="only the --lens figures")
    parser.add_argument("--baseline", type=Path, default=None,
                        help="a checkout of another simgen: compare its bare renderer's fps")
    parser.add_argument("--baseline-only", action="store_true",
                        help="only the --baseline figures")
    args = parser.parse_args()
    if args.baseline is not None and (problem := checkout_problem(args.baseline,
                                                                   "--baseline")):
        parser.error(problem)
    if args.baseline_only and args.baseline is None:
        parser.error("--baseline-only needs --baseline TREE")
    load_before = os.getloadavg()[0]
    figures: dict = {"height": args.height, "width": args.width, "cameras": 5,
                     "frames": args.frames, "cpus": os.cpu_count(),
                     "loadavg_before": round(load_before, 2)}
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["SIMGEN_CACHE"] = str(Path(tmp) / "cache")  # starts empty: builds measured
        for renderer in args.renderers.split(","):
            skip = args.instances_only or args.baseline_only or args.sensor_only \
                or args.lens_only
            figures[renderer] = {} if skip else measure(
                renderer, args.frames, args.height, args.width, Path(tmp))
            if args.baseline is not None:
                figures[renderer].update(measure_baseline(renderer, args.frames, args.height,
                                                          args.width, args.baseline.resolve()))
            if args.instances or args.instances_only:
                figures[renderer].update(measure_instances(renderer, args.frames, args.height,
                                                           args.width, Path(tmp)))
            if args.sensor or args.sensor_only:
                figures[renderer].update(measure_sensor(renderer, args.frames, args.height,
                                                        args.width, Path(tmp)))
            if args.lens or args.lens_only:
                figures[renderer].update(measure_lens(renderer, args.frames, args.height,
                                                      args.width, Path(tmp)))
            print(renderer, json.dumps(figures[renderer]), file=sys.stderr, flush=True)
    if "fps_1" in figures.get("filament", {}) and "fps_1" in figures.get("classic", {}):
        figures["filament_over_classic"] = round(
            figures["classic"]["fps_1"] / figures["filament"]["fps_1"], 2)
        figures["filament_over_classic_shard4"] = round(
            figures["classic"]["fps_1_shard4"] / figures["filament"]["fps_1_shard4"], 2)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
