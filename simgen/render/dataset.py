"""A dataset: shards rendered in this process or in spawned workers, ``dataset.json`` last."""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Iterable
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from simgen.conventions import CLASS_NAMES
from simgen.errors import UsageError, WorkerError
from simgen.files import PARTIAL_SUFFIX, partial_path, refuse_existing, require_space
from simgen.parallel import death_of, process_pool, spawn_context
from simgen.render.backend import VULKAN_PACKAGES, RenderError, filament_problem
from simgen.render.shard import FrameSource, RenderPlan, render_shard
from simgen.shards import (
    DATASET_JSON,
    SHARD_GLOB,
    read_attrs,
    sha256_file,
    shard_name,
    write_dataset_json,
)

# Worker processes: one FrameSource (model + GL context) each, made once by the initializer.
_WORKER: dict = {}


def _init_worker(plan: RenderPlan, queue, one_thread: bool) -> None:
    if one_thread:
        os.environ.setdefault("LP_NUM_THREADS", "1")
    _WORKER["source"] = FrameSource(plan)
    _WORKER["queue"] = queue


def _worker_render(index: int) -> dict:
    queue = _WORKER["queue"]
    return render_shard(_WORKER["source"], index, tick=queue.put)


#: Bytes per camera pixel a shard takes at the least (RGB + depth + seg compress to about 3-5
#: in our scenes): below this much free space a render clearly cannot fit and is refused.
MIN_BYTES_PER_PIXEL = 1.5


def _shard_is_complete(path: Path, plan: RenderPlan) -> bool:
    """True if ``path`` is a finished shard of exactly these settings."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            attrs = read_attrs(f)
            frames = f["frame"].shape[0]
    except (OSError, KeyError):
        return False
    if attrs.get("render") != json.loads(json.dumps(plan.settings_json())):
        raise UsageError(
            f"{path} was rendered with other settings; use --force to render {plan.out} anew "
            "or the original flags with --resume"
        )
    return frames == len(plan.shard_frames(int(path.stem.split("-")[1])))


def _check_writable(out: Path) -> None:
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"cannot write {out}: {parent} is not a writable directory")


def _remove_partials(out: Path, indices: Iterable[int]) -> None:
    for i in indices:
        partial_path(out / shard_name(i)).unlink(missing_ok=True)


def render_dataset(
    plan: RenderPlan,
    workers: int = 1,
    shard_index: int = 0,
    num_shards: int = 1,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
) -> dict | None:
    """Render the shards of ``plan`` (or the slice ``shard_index`` of ``num_shards``).

    Shard i belongs to slice ``i % num_shards``. ``dataset.json`` is written by whichever
    slice finds every shard complete when it finishes.

    Args:
        plan: what to render and where.
        workers: processes (each its own GL context); 1 renders in this process.
        shard_index, num_shards: the slice of shards for this process (batch schedulers).
        resume: keep complete shards of the same settings, redo the rest.
        force: delete this dataset's existing files first.
        progress: show a progress bar (on stderr).

    Returns:
        The ``dataset.json`` contents once the dataset is complete, else None.

    Raises:
        UsageError: bad arguments or an existing output without ``--force``/``--resume``.
        RenderError: a worker died or the GL backend failed; no partial shard is left.
    """
    from tqdm import tqdm

    if not isinstance(workers, int) or workers < 1:
        raise UsageError(f"--workers must be a positive integer, got {workers!r}")
    if num_shards < 1 or not 0 <= shard_index < num_shards:
        raise UsageError(
            f"--shard-index {shard_index} must lie in 0..{num_shards - 1} (--num-shards "
            f"{num_shards})"
        )
    if resume and force:
        raise UsageError("--resume and --force contradict each other; pick one")
    if plan.renderer == "filament" and (problem := filament_problem()) is not None:
        # Checked here: a Vulkan that fails inside this process aborts it.
        raise RenderError(f"the Filament renderer cannot start ({problem}); install Vulkan "
                          f"(Debian: apt-get install {VULKAN_PACKAGES}) or render with "
                          "renderer='classic'")
    out = plan.out
    mine = [i for i in range(plan.num_shards) if i % num_shards == shard_index]
    _check_writable(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory")
    existing = [out / shard_name(i) for i in mine if (out / shard_name(i)).exists()]
    has_json = (out / DATASET_JSON).exists()
    if force and out.is_dir():
        if num_shards > 1:  # a slice clears only its own shards: others may be writing theirs
            victims = [p for i in mine for p in (out / shard_name(i),
                                                 partial_path(out / shard_name(i)))]
        else:
            victims = [*out.glob(SHARD_GLOB), *out.glob(".shard-*" + PARTIAL_SUFFIX)]
        for p in victims:
            p.unlink(missing_ok=True)
        (out / DATASET_JSON).unlink(missing_ok=True)
    elif not resume and (has_json or existing):
        what = "a dataset" if has_json else f"{len(existing)} shard(s) of an interrupted render"
        refuse_existing(out, what, resumable=True)

    todo = [i for i in mine if not (resume and _shard_is_complete(out / shard_name(i), plan))]
    f = plan.formation
    pixels = sum(len(plan.shard_frames(i)) for i in todo) * f.cameras * f.height * f.width
    require_space(out, int(MIN_BYTES_PER_PIXEL * pixels), f"{len(todo)} shard(s)")
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    _remove_partials(out, todo)
    total = sum(len(plan.shard_frames(i)) for i in todo)
    bar = tqdm(total=total, unit="frame", desc=f"render {out}", disable=not progress,
               dynamic_ncols=True)
    hashes: dict[int, str] = {}  # shard index -> sha256 computed when it was finalized
    try:
        if len(todo) <= 1 or (workers == 1 and len(todo) <= _shards_per_process(plan)):
            source = FrameSource(plan) if todo else None
            try:
                for k, i in enumerate(todo):
                    hashes[i] = render_shard(source, i, tick=bar.update)["sha256"]
                    if k == 0 and len(todo) > 1:  # the first shard tells the real size
                        rest = sum(len(plan.shard_frames(j)) for j in todo[1:])
                        per_frame = (out / shard_name(i)).stat().st_size / len(plan.shard_frames(i))
                        require_space(out, int(0.9 * per_frame * rest),
                                      f"the other {len(todo) - 1} shard(s)")
            finally:
                if source is not None:
                    source.close()
        else:
            hashes = _render_in_workers(plan, todo, min(workers, len(todo)), bar,
                                        one_thread=workers > 1)
    except BaseException:
        _remove_partials(out, todo)
        if created and not any(out.iterdir()):
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        bar.close()
    return _finish_dataset(plan, hashes)


def _shards_per_process(plan: RenderPlan) -> int | float:
    """Shards one process renders before a fresh one replaces it (Filament leaves memory that
    only the process's exit frees: :func:`simgen.render.filament.frames_per_process`)."""
    from simgen.render.filament import frames_per_process

    if plan.renderer != "filament":
        return float("inf")
    return max(1, frames_per_process() // plan.frames_per_shard)


def _render_in_workers(plan: RenderPlan, todo: list[int], workers: int, bar,
                       one_thread: bool = True) -> dict[int, str]:
    """Render shards ``todo`` in ``workers`` spawned processes; return their sha256 by index.

    The shards go in batches of ``workers x`` :func:`_shards_per_process`, each batch to a
    fresh pool: a process renders about that many shards, then exits (freeing what it leaked).
    """
    queue = spawn_context().Queue()
    per_pool = min(len(todo), workers * _shards_per_process(plan))
    hashes: dict[int, str] = {}
    for start in range(0, len(todo), per_pool):
        batch = todo[start:start + per_pool]
        hashes.update(_render_pool(plan, batch, min(workers, len(batch)), bar, queue,
                                   one_thread))
    return hashes


def _render_pool(plan: RenderPlan, todo: list[int], workers: int, bar, queue,
                 one_thread: bool) -> dict[int, str]:
    """One pool of ``workers`` processes renders shards ``todo``."""
    with process_pool(workers, _init_worker, (plan, queue, one_thread)) as pool:
        futures = {pool.submit(_worker_render, i): i for i in todo}
        pending = set(futures)
        hashes: dict[int, str] = {}
        try:
            while pending:
                while not queue.empty():
                    bar.update(queue.get())
                done = {f for f in pending if f.done()}
                for f in done:
                    hashes[futures[f]] = f.result()["sha256"]  # re-raises a worker's error
                pending -= done
                time.sleep(0.05)
            while not queue.empty():
                bar.update(queue.get())
        except BrokenProcessPool:
            lost = ", ".join(shard_name(futures[f]) for f in sorted(pending, key=futures.get))
            raise WorkerError(
                f"a render worker {death_of(pool)} while shard(s) {lost} were unfinished; their "
                f"partial files were removed; run the same command with --resume to finish "
                f"{plan.out}"
            ) from None
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    return hashes


def _finish_dataset(plan: RenderPlan, hashes: dict[int, str]) -> dict | None:
    """Write ``dataset.json`` if every shard is complete; return it (None if not yet).

    ``hashes`` holds the sha256 of the shards this process just wrote; only the others (kept
    by ``--resume``, or written by other slices) are read again to hash them.
    """
    shards = []
    for i in range(plan.num_shards):
        path = plan.out / shard_name(i)
        if not path.exists():
            return None
        shards.append({"file": path.name, "frames": len(plan.shard_frames(i)),
                       "sha256": hashes.get(i) or sha256_file(path)})
    f = plan.formation
    meta = {
        "formation": f.formation, "seed": f.seed, "num_cameras": f.cameras,
        "height": f.height, "width": f.width, "fovy_deg": f.fovy_deg,
        "class_names": list(CLASS_NAMES), "frames_per_shard": plan.frames_per_shard,
        "render": plan.settings_json(),
        "instances": plan.instances,
    }
    return write_dataset_json(plan.out, meta, shards)


