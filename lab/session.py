"""What one invocation of ``simgen demo`` or ``simgen experiment`` shares: the common
options, process-wide setup, and where and when the numbers were made (the report header and
``results.json``). Its numbered stage lines are :class:`lab.stages.Stages`.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from collections.abc import Mapping
from datetime import datetime, timezone
from typing import TYPE_CHECKING, Any

from lab.scale import NOISE_LEVELS
from lab.tables import METRICS
from simgen import __version__
from simgen.core.errors import UsageError
from simgen.core.flags import add_shared_argument
from train.config import DEVICES

if TYPE_CHECKING:
    from lab.result import RunResult
    from lab.scale import RunSpec, Scale
    from lab.workspace import Workspace


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    """``--device``, ``--threads``, ``--seed``, ``--no-progress``."""
    parser.add_argument("--device", default="auto", choices=DEVICES,
                        help="where to train and evaluate (auto: CUDA when present)")
    parser.add_argument("--threads", type=int, default=argparse.SUPPRESS,
                        help="CPU threads of torch; without it torch's choice (one per core); "
                             "on a machine busy with other jobs, 1 is often several times "
                             "faster (OpenMP threads wait on each other)")
    parser.add_argument("--jobs", type=int, default=1,
                        help="datasets rendered or corrupted, and training runs, at once, "
                             "each in its own process (default 1; a dataset's bytes do "
                             "not depend on it); on a CPU, --jobs 2 on two cores "
                             "finishes sooner than one run with two threads; each training "
                             "job gets --threads threads (default: the cores divided among "
                             "the jobs)")
    add_shared_argument(parser, "seed", help="seed of rendering, corruption and training")
    add_shared_argument(parser, "no_progress", help="no progress bars")
    add_shared_argument(parser, "renderer")


def setup(args: argparse.Namespace) -> None:
    """Process-wide setup at the top of a command: check the trainer is there, choose the GL
    backend (before anything imports mujoco), set torch's thread count.

    Raises:
        UsageError: no trainer, or a bad ``--threads``.
    """
    from simgen.render.backend import choose_renderer, select_gl_backend

    try:
        import torch  # noqa: F401

        import train.api  # noqa: F401
    except ModuleNotFoundError as e:
        raise UsageError(f"the trainer cannot be imported ({e}); install it with: "
                         "pip install 'simgen[train]'") from None
    select_gl_backend()  # a no-op under simgen's CLI, which chose it; kept for Python callers
    args.renderer, notice = choose_renderer(getattr(args, "renderer", None))
    if notice:
        print(f"simgen: notice: {notice}", file=sys.stderr)
    threads = getattr(args, "threads", None)
    if threads is not None:
        if threads < 1:
            raise UsageError(f"--threads {threads} must be at least 1")
        import torch

        torch.set_num_threads(threads)
    jobs = getattr(args, "jobs", 1)
    if jobs < 1:
        raise UsageError(f"--jobs {jobs} must be at least 1")


def job_threads(args: argparse.Namespace) -> int:
    """Torch threads of each training job: ``--threads``, else the cores divided among
    ``--jobs`` (at least one)."""
    threads = getattr(args, "threads", None)
    if threads is not None:
        return threads
    return max(1, (os.cpu_count() or 1) // max(1, getattr(args, "jobs", 1)))


def machine_description() -> dict[str, Any]:
    """Where the numbers were made: host, CPU count, Python, and the GPU when there is one."""
    info: dict[str, Any] = {
        "platform": platform.platform(), "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(), "python": platform.python_version(),
        "simgen_version": __version__,
    }
    try:
        import torch

        info["torch_version"] = str(torch.__version__)
        info["gpu"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    except ImportError:
        info["gpu"] = None
    return info


def _split_words(scale: Scale) -> str:
    """The data and its split, in words."""
    size = f"{scale.height}x{scale.width}"
    f = scale.flights
    if f is None:
        return (f"{scale.frames} frames per formation at {size} in {scale.num_shards} shards "
                f"(split by shard: test = the last {scale.test_fraction:.0%} of the trajectory)")
    return (f"per formation {f.train} training, {f.val} validation and {f.test} test flight(s) "
            f"on different paths over one harbour and {f.unseen} over an unseen harbour, "
            f"{scale.frames} frames each at {size} (split by flight)")


def _warm_words(scale: Scale) -> str:
    """The warm start, in words (empty without one)."""
    if not scale.warm_start:
        return ""
    return (f", each starting from the warm start ({scale.warm_start} steps of a baseline on "
            f"every formation's clean training flights; its "
            f"{scale.warm_start_parts.replace('+', ' and ')})")


def report_header(command: str, scale: Scale, seconds: float,
                  results: Mapping[RunSpec, RunResult], made: Mapping[str, Any] | None = None,
                  ) -> str:
    """Markdown lines: the command, the date, the machine, the scale, the times.

    ``seconds`` is this invocation's wall time; a resumed workspace also reports the training
    and evaluation time its runs recorded when they were made. ``made``: the ``date``,
    ``machine`` and ``report_torch_threads`` of the ``results.json`` the tables are rewritten
    from (:func:`lab.experiment.report_from_results`); without it, now and this machine.
    """
    import torch

    if made is None:
        m = machine_description()
        when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
        threads: Any = torch.get_num_threads()
    else:
        m = made["machine"]
        when = datetime.strptime(made["date"], "%Y-%m-%dT%H:%M:%SZ").strftime(
            "%Y-%m-%d %H:%M UTC")
        threads = made.get("report_torch_threads", "not recorded")
    hw = f"{m['cpu_count']} CPU cores" + (f", GPU {m['gpu']}" if m.get("gpu") else ", no GPU")
    run_seconds = sum(sum(r.seconds.values()) for r in results.values())
    return (
        f"Command: `simgen {command}`  \n"
        f"Date: {when}; machine: {m['platform']}, {hw}, torch threads "
        f"{threads}; simgen {m.get('simgen_version', __version__) if made else __version__}, "
        f"torch {m.get('torch_version', '?')}  \n"
        f"Scale `{scale.name}`: {_split_words(scale)}; networks at "
        f"{'x'.join(map(str, scale.resize)) if scale.resize else 'that size'}, width "
        f"{scale.width_mult}, {scale.steps} optimiser steps of {scale.batch_size} frames "
        f"per model{_warm_words(scale)}  \n"
        f"Wall time of this invocation {seconds / 60:.1f} min; training and evaluation of the "
        f"{len(results)} runs {run_seconds / 60:.1f} min, summed over the runs as each recorded "
        "it (runs trained side by side with --jobs overlap)\n"
    )


def results_document(ws: Workspace, results: Mapping[RunSpec, RunResult],
                     seconds: float) -> dict[str, Any]:
    """``results.json``: every number with the config that made it, and where and when."""
    return {
        "command": f"simgen {ws.command}", "scale": ws.scale.to_json(), "seed": ws.seed,
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": machine_description(), "wall_seconds": round(seconds, 1),
        "protocol": {
            "noise_levels": list(NOISE_LEVELS), "metrics": [k for k, _, _ in METRICS],
            "baseline": "trained on the clean dataset",
            "others": "trained on the clean, 1-noisy and 2-noisy datasets together",
            "test_split": ("the last shards of each trajectory (train.data.split_shards)"
                           if ws.scale.flights is None else
                           "whole flights: the test flight (another path over the training "
                           "harbour) and the unseen-harbour flight; never a training flight")
                          + "; metrics over all cameras, and under noisy/clean per camera group",
            "flights": {f"{f.role}{f.index}": {"harbour_seed": f.harbour_seed,
                                              "path_seed": f.path_seed}
                        for f in ws.flights() if f is not None},
        },
        "runs": [r.to_json() for r in results.values()],
    }
