"""The scale-out recipes of docs/scale.md, run for real on a one-node SLURM cluster
(``scripts/slurm-local.sh``): an ``sbatch --array`` render and the corrupt step after it
(``--dependency=afterok``) make the same bytes as one process, and a task cancelled in the
middle of a shard is finished by resubmitting the same array with ``--resume``.

The cluster is started once for the module in a folder of its own, on free ports, and stopped
at the end; where it cannot start (not root and no SLURM installed), the tests skip and say why.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from simgen.core.shards import sha256_file

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "slurm-local.sh"
SIMGEN = str(Path(sys.executable).with_name("simgen"))
pytestmark = pytest.mark.slow

#: A small render: 4 shards of 3 frames, classic renderer (fast on a CPU).
RENDER = ("--formation circle --frames 12 --frames-per-shard 3 --height 48 --width 64 "
          "--renderer classic --no-progress")
CORRUPT = "--noisy 2 --seed 0 --no-progress"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    """SLURM_CONF of a running one-node cluster (skips where none can start)."""
    if not sys.platform.startswith("linux"):
        pytest.skip("SLURM's local cluster needs Linux")
    folder = tmp_path_factory.mktemp("slurm")
    env = {**os.environ, "SIMGEN_SLURM_DIR": str(folder),
           "SIMGEN_SLURMCTLD_PORT": str(_free_port()), "SIMGEN_SLURMD_PORT": str(_free_port())}
    done = subprocess.run(["bash", str(SCRIPT), "start"], env=env, capture_output=True,
                          text=True, timeout=300)
    if done.returncode != 0:
        reason = (done.stderr.strip().splitlines() or ["no output"])[-1]
        pytest.skip(f"no local SLURM cluster: {reason}")
    conf = done.stdout.strip().rpartition("SLURM_CONF=")[2]
    assert Path(conf).is_file(), done.stdout
    yield conf
    subprocess.run(["bash", str(SCRIPT), "stop"], env=env, capture_output=True, timeout=60)
    leftover = subprocess.run(["pgrep", "-f", str(folder)], capture_output=True, text=True)
    assert leftover.stdout.strip() == "", "slurm-local.sh stop left daemons running"


def _sbatch(conf: str, cwd: Path, *args: str) -> str:
    """Submit (``sbatch --parsable``), return the job id."""
    done = subprocess.run(["sbatch", "--parsable", *args], cwd=cwd, capture_output=True,
                          text=True, env={**os.environ, "SLURM_CONF": conf}, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip().split(";")[0]


def _wait(conf: str, job: str, timeout: float = 600) -> None:
    """Wait until the scheduler lists no task of ``job`` (``squeue``)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        listed = subprocess.run(["squeue", "-h", "-j", job, "-o", "%i %T"], capture_output=True,
                                text=True, env={**os.environ, "SLURM_CONF": conf})
        if listed.returncode == 0 and not listed.stdout.strip():
            return
        time.sleep(0.5)
    raise AssertionError(f"job {job} still queued after {timeout} s")


def _fingerprint(folder: Path) -> dict:
    """Every shard's sha256 and dataset.json's bytes."""
    out = {p.name: sha256_file(p) for p in sorted(folder.glob("shard-*.h5"))}
    out["dataset.json"] = (folder / "dataset.json").read_text()
    return out


def _one_process(cwd: Path) -> tuple[dict, dict]:
    """The same render and corrupt in one process each, from ``cwd`` (relative paths, so the
    recorded paths are the same as the cluster's)."""
    cwd.mkdir(parents=True, exist_ok=True)
    for argv in ([SIMGEN, "render", *RENDER.split(), "--out", "data/clean"],
                 [SIMGEN, "corrupt", "data/clean", *CORRUPT.split(), "--out", "data/noisy"]):
        done = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
    return _fingerprint(cwd / "data/clean"), _fingerprint(cwd / "data/noisy")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return _one_process(tmp_path_factory.mktemp("one-process"))


def _array_render(num_shards: int, extra: str = "") -> str:
    """The documented array line: one slice per task, ``--resume`` so a rerun completes."""
    return (f"{SIMGEN} render {RENDER} --out data/clean --shard-index $SLURM_ARRAY_TASK_ID "
            f"--num-shards {num_shards} --resume {extra}")


def test_an_array_render_and_its_corrupt_step_match_one_process(slurm, reference, tmp_path):
    (tmp_path / "data").mkdir()  # the shared folder the slices write into
    render = _sbatch(slurm, tmp_path, "--array=0-1", "-o", "render-%a.log",
                     "--wrap", _array_render(2))
    corrupt = _sbatch(slurm, tmp_path, f"--dependency=afterok:{render}", "-o", "corrupt.log",
                      "--wrap", f"{SIMGEN} corrupt data/clean {CORRUPT} --out data/noisy")
    _wait(slurm, corrupt)
    logs = "".join(p.read_text() for p in sorted(tmp_path.glob("*.log")))
    clean, noisy = reference
    assert _fingerprint(tmp_path / "data/clean") == clean, logs
    assert _fingerprint(tmp_path / "data/noisy") == noisy, logs
    info = subprocess.run([SIMGEN, "info", "data/noisy"], cwd=tmp_path, capture_output=True,
                          text=True)
    assert info.returncode == 0, info.stdout


def test_a_task_cancelled_mid_shard_is_finished_by_resubmitting_with_resume(
        slurm, reference, tmp_path):
    (tmp_path / "data").mkdir()
    # One task per shard; task 3 starts after a pause and is cancelled while it writes.
    first = _sbatch(slurm, tmp_path, "--array=0-3", "-o", "render-%a.log", "--wrap",
                    "if [ $SLURM_ARRAY_TASK_ID = 3 ]; then sleep 2; fi; " + _array_render(4))
    clean = tmp_path / "data" / "clean"
    deadline = time.monotonic() + 300
    cancelled = False
    while time.monotonic() < deadline and not cancelled:
        if (clean / ".shard-00003.h5.partial").exists():
            subprocess.run(["scancel", f"{first}_3"], env={**os.environ, "SLURM_CONF": slurm},
                           check=True)
            cancelled = True
        time.sleep(0.02)
    _wait(slurm, first)
    if not cancelled or (clean / "dataset.json").exists():
        pytest.skip("shard 3 finished before its cancel landed (a fast machine)")
    assert not (clean / "shard-00003.h5").exists()
    assert len(list(clean.glob("shard-*.h5"))) == 3  # the other tasks finished theirs
    again = _sbatch(slurm, tmp_path, "--array=0-3", "-o", "again-%a.log", "--wrap",
                    _array_render(4))
    _wait(slurm, again)
    logs = "".join(p.read_text() for p in sorted(tmp_path.glob("*.log")))
    assert _fingerprint(clean) == reference[0], logs
    assert not list(clean.glob(".*.partial")) and not list(clean.glob(".simgen*.lock")), logs
    assert json.loads((clean / "dataset.json").read_text())["frames"] == 12


def test_an_unknown_verb_gets_the_usage():
    done = subprocess.run(["bash", str(SCRIPT), "bogus"], capture_output=True, text=True)
    assert done.returncode == 2 and "usage:" in done.stderr


#: A tiny training run: two processes of batch 2 over 4 training frames, one epoch.
TRAIN = ("-m train --data {data} --model mp --out {out} --epochs 1 --device cpu --seed 0 "
         "--width-mult 0.25 --feature-channels 16 --decoder-channels 8,8,8,8,8 "
         "--batch-size 2 --no-progress --lr 1e-3")


def _weights(checkpoint: Path) -> dict:
    import torch

    return torch.load(checkpoint, map_location="cpu", weights_only=True)["model"]


def test_srun_torchrun_trains_as_torchrun_does(slurm, synthetic_dataset, tmp_path):
    """The docs' multi-node launch: srun starts one torchrun per node, whose rendezvous comes
    from SLURM's variables; on one node of two CPU processes (gloo) its checkpoint holds the
    weights of the same run launched by torchrun directly."""
    torchrun = Path(sys.executable).with_name("torchrun")
    if not torchrun.exists():
        pytest.skip("torchrun is not installed beside this python")
    data = synthetic_dataset("clean", frames=8, frames_per_shard=2, height=32, width=32)
    env = {**os.environ, "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    direct = subprocess.run([str(torchrun), "--standalone", "--nproc_per_node", "2",
                             *TRAIN.format(data=data, out=tmp_path / "direct").split()],
                            env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert direct.returncode == 0, direct.stderr[-2000:]
    port = _free_port()
    launch = (f"head=$(scontrol show hostnames $SLURM_JOB_NODELIST | head -n 1); "
              f"srun {torchrun} --nnodes $SLURM_JOB_NUM_NODES --nproc_per_node 2 "
              f"--rdzv_id $SLURM_JOB_ID --rdzv_backend c10d --rdzv_endpoint $head:{port} "
              + TRAIN.format(data=data, out=tmp_path / "slurm"))
    job = subprocess.run(["sbatch", "--parsable", "--wait", "--nodes", "1", "--ntasks-per-node",
                          "1", "--cpus-per-task", "2", "-o", "train.log", "--wrap", launch],
                         cwd=tmp_path, capture_output=True, text=True, timeout=600,
                         env={**env, "SLURM_CONF": slurm})
    log = (tmp_path / "train.log").read_text() if (tmp_path / "train.log").exists() else ""
    assert job.returncode == 0, job.stderr + log[-2000:]
    assert json.loads((tmp_path / "slurm" / "run.json").read_text())["world_size"] == 2
    a, b = _weights(tmp_path / "direct" / "best.pt"), _weights(tmp_path / "slurm" / "best.pt")
    assert a.keys() == b.keys()
    assert all((a[k] == b[k]).all() for k in a), "the two launches trained other weights"
