"""How a rendered dataset's shards are made: in this process or in spawned workers.

The output folder is a :class:`simgen.core.job.DatasetJob`'s; this module only renders its shards.
"""

from __future__ import annotations

import os
import time
from concurrent.futures.process import BrokenProcessPool

from simgen.core.conventions import CLASS_NAMES
from simgen.core.errors import WorkerError
from simgen.core.job import DatasetJob, PlannedShard, complete_dataset
from simgen.core.limits import check_workers
from simgen.core.parallel import death_of, process_pool, spawn_context
from simgen.core.schema import LENS_SCHEMA_VERSION, REMAKE_OUT
from simgen.core.shards import shard_name
from simgen.render.backend import VULKAN_PACKAGES, RenderError, filament_problem, render_driver
from simgen.render.shard import FrameSource, RenderPlan, render_command, render_shard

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


def planned_shards(plan: RenderPlan) -> list[PlannedShard]:
    """The shards of ``plan``, each with the settings a finished one records (attr ``render``)."""
    identity = {"render": plan.to_json()}
    return [PlannedShard(shard_name(i), len(plan.shard_frames(i)), identity)
            for i in range(plan.num_shards)]


def rendered(plan: RenderPlan) -> dict | None:
    """The ``dataset.json`` of ``plan.out`` if it already is ``plan``'s complete dataset, else
    None. Cheap: no image is read (the lab asks this before it renders)."""
    return complete_dataset(plan.out, planned_shards(plan))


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
    slice finds every shard complete when it finishes. The output folder is handled by a
    :class:`simgen.core.job.DatasetJob` (checks, lock, ``--force``/``--resume``, clean-up).

    Args:
        plan: what to render and where.
        workers: processes (each its own GL context); 1 renders in this process.
        shard_index, num_shards: the slice of shards for this process (batch schedulers).
        resume: keep complete shards of the same settings, redo the rest; a dataset already
            complete with these settings is returned as it is.
        force: delete this dataset's existing files first.
        progress: show a progress bar (on stderr).

    Returns:
        The ``dataset.json`` contents once the dataset is complete, else None.

    Raises:
        UsageError: bad arguments or an existing output without ``--force``/``--resume``.
        ResourceError: a worker died, the GL backend failed, the disk is full or another
            process writes ``plan.out``; no partial shard is left.
    """
    from tqdm import tqdm

    check_workers(workers)
    if plan.renderer == "filament" and (problem := filament_problem()) is not None:
        # Checked here: a Vulkan that fails inside this process aborts it.
        raise RenderError(f"the Filament renderer cannot start ({problem}); install Vulkan "
                          f"(Debian: apt-get install {VULKAN_PACKAGES}) or render with "
                          "renderer='classic'")
    render_driver(plan.renderer)  # probed once here: the workers inherit the answer
    out, f = plan.out, plan.formation
    with DatasetJob(out, planned_shards(plan), force=force, resume=resume,
                    part=(shard_index, num_shards)) as job:
        todo = [int(s.name.split("-")[1].split(".")[0]) for s in job.todo]
        frames = sum(s.frames for s in job.todo)
        job.require_space(int(MIN_BYTES_PER_PIXEL * frames * f.cameras * f.height * f.width),
                          f"{len(todo)} shard(s)")
        bar = tqdm(total=frames, unit="frame", desc=f"render {out}", disable=not progress,
                   dynamic_ncols=True)
        try:
            # One process renders at most _shards_per_process shards: beyond that, fresh
            # worker processes take over (Filament leaves memory only a process's exit frees).
            if len(todo) <= 1 or (workers == 1 and len(todo) <= _shards_per_process(plan)):
                _render_here(plan, todo, job, bar)
            else:
                for i, entry in _render_in_workers(plan, todo, min(workers, len(todo)), bar,
                                                   one_thread=workers > 1).items():
                    job.finished(shard_name(i), entry["sha256"], entry.get("arrays"))
        finally:
            bar.close()
        return job.finish(_manifest(plan))


def _render_here(plan: RenderPlan, todo: list[int], job: DatasetJob, bar) -> None:
    """Render shards ``todo`` in this process, one :class:`FrameSource` for all."""
    if not todo:
        return
    source = FrameSource(plan)
    try:
        for k, i in enumerate(todo):
            then = todo[k + 1] if k + 1 < len(todo) else None
            entry = render_shard(source, i, bar.update, then)
            job.finished(shard_name(i), entry["sha256"], entry.get("arrays"))
            if k == 0 and len(todo) > 1:  # the first shard tells the real size
                rest = sum(len(plan.shard_frames(j)) for j in todo[1:])
                per_frame = (plan.out / shard_name(i)).stat().st_size / len(plan.shard_frames(i))
                job.require_space(int(0.9 * per_frame * rest),
                                  f"the other {len(todo) - 1} shard(s)")
    finally:
        source.close()


def _shards_per_process(plan: RenderPlan) -> int | float:
    """Shards one process renders before a fresh one replaces it (Filament leaves memory that
    only the process's exit frees: :func:`simgen.render.filament.frames_per_process`)."""
    from simgen.render.filament import frames_per_process

    if plan.renderer != "filament" or (frames := frames_per_process()) is None:
        return float("inf")
    return max(1, frames // plan.frames_per_shard)


def _render_in_workers(plan: RenderPlan, todo: list[int], workers: int, bar,
                       one_thread: bool = True) -> dict[int, dict]:
    """Render shards ``todo`` in ``workers`` spawned processes; return their entries
    (``{"file", "frames", "sha256", "arrays"}``) by index.

    The shards go in batches of ``workers x`` :func:`_shards_per_process`, each batch to a
    fresh pool: a process renders about that many shards, then exits (freeing what it leaked).
    """
    queue = spawn_context().Queue()
    per_pool = min(len(todo), workers * _shards_per_process(plan))
    hashes: dict[int, dict] = {}
    for start in range(0, len(todo), per_pool):
        batch = todo[start:start + per_pool]
        hashes.update(_render_pool(plan, batch, min(workers, len(batch)), bar, queue,
                                   one_thread))
    return hashes


def _render_pool(plan: RenderPlan, todo: list[int], workers: int, bar, queue,
                 one_thread: bool) -> dict[int, dict]:
    """One pool of ``workers`` processes renders shards ``todo``."""
    with process_pool(workers, _init_worker, (plan, queue, one_thread)) as pool:
        futures = {pool.submit(_worker_render, i): i for i in todo}
        pending = set(futures)
        hashes: dict[int, dict] = {}
        try:
            while pending:
                while not queue.empty():
                    bar.update(queue.get())
                done = {f for f in pending if f.done()}
                for f in done:
                    hashes[futures[f]] = f.result()  # re-raises a worker's error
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


def _manifest(plan: RenderPlan) -> dict:
    """``dataset.json``'s keys besides the shard list (docs/schema.md)."""
    f = plan.formation
    return {
        "formation": f.formation, "seed": f.seed, "num_cameras": f.cameras,
        "height": f.height, "width": f.width, "fovy_deg": f.fovy_deg,
        "class_names": list(CLASS_NAMES), "frames_per_shard": plan.frames_per_shard,
        "render": plan.to_json(),
        "remake": render_command(plan.to_json(), REMAKE_OUT),
        "instances": plan.instances,
        # a lens's shards are version 3 (simgen.core.schema.LENS_SCHEMA_VERSION), as is it
        **({} if plan.lens == "pinhole" else {"schema_version": LENS_SCHEMA_VERSION}),
    }
