"""SIGTERM and SIGHUP (what ``kill``, SLURM's ``scancel``, systemd and docker send) stop a
command as Ctrl-C does: one line, exit status 128 + the signal, no partial file or lock left,
and ``--resume`` finishes the dataset."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from simgen.cli import Terminated, signals_as_interrupt

REPO = Path(__file__).resolve().parents[1]
SIMGEN = [sys.executable, "-m", "simgen"]
RENDER = ["render", "--formation", "circle", "--frames", "12", "--frames-per-shard", "3",
          "--height", "48", "--width", "64", "--renderer", "classic", "--no-progress"]


def _stop_when_writing(argv: list[str], out: Path, signum: int, cwd: Path
                       ) -> subprocess.CompletedProcess:
    """Run ``argv``; send ``signum`` once a partial shard appears in ``out``."""
    proc = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if out.is_dir() and list(out.glob(".*.partial")):
            proc.send_signal(signum)
            break
        time.sleep(0.01)
    stdout, stderr = proc.communicate(timeout=300)
    return subprocess.CompletedProcess(argv, proc.returncode, stdout, stderr)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_render_stopped_by_a_signal_cleans_up_and_resumes(signum, tmp_path):
    out = tmp_path / "data"
    done = _stop_when_writing([*SIMGEN, *RENDER, "--out", str(out)], out, signum, tmp_path)
    if done.returncode == 0:
        pytest.skip("the render finished before the signal landed")
    name = signal.Signals(signum).name
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 128 + signum, done.stderr
    assert lines == [f"simgen render: stopped by {name}; partial files were removed (where "
                     "the command takes --resume, it finishes the rest)"]
    assert not list(out.glob(".*.partial")) and not list(out.glob(".simgen*.lock"))
    assert not (out / "dataset.json").exists()
    again = subprocess.run([*SIMGEN, *RENDER, "--out", str(out), "--resume"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert json.loads((out / "dataset.json").read_text())["frames"] == 12


def test_training_stopped_by_sigterm_says_so(synthetic_dataset, tmp_path):
    pytest.importorskip("torch")
    data = synthetic_dataset("clean", frames=8, frames_per_shard=2, height=32, width=32)
    run = tmp_path / "run"
    argv = [*SIMGEN, "train", "--data", str(data), "--out", str(run), "--model", "baseline",
            "--epochs", "50", "--width-mult", "0.25", "--feature-channels", "16",
            "--decoder-channels", "8,8,8,8,8", "--batch-size", "2", "--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(argv, cwd=tmp_path, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None \
            and not (run / "metrics.jsonl").exists():
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 143, stderr
    assert stderr.strip().splitlines()[-1].startswith("simgen train: stopped by SIGTERM")
    assert not list(run.glob("*.tmp*")) and not list(run.glob(".*partial*"))


POOL_SCRIPT = """
import os, sys, time
from simgen.cli import signals_as_interrupt
from simgen.core.parallel import process_pool

def work(path):
    with open(path + ".tmp", "w") as f:
        f.write(str(os.getpid()))
    os.replace(path + ".tmp", path)
    time.sleep(300)

if __name__ == "__main__":
    with signals_as_interrupt(), process_pool(2) as pool:
        for future in [pool.submit(work, os.path.join(sys.argv[1], str(i))) for i in range(2)]:
            future.result()
"""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_pool_s_workers_stop_with_their_parent(signum, tmp_path):
    """A signal reaches only the process it is sent to (``kill`` and ``scancel`` send it to the
    command, not to its workers): the workers of a pool the command leaves on it stop too,
    instead of running on as orphans that keep writing into the output."""
    script = tmp_path / "pool.py"
    script.write_text(POOL_SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path)], cwd=REPO,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(tmp_path.glob("[01]"))) < 2:
        time.sleep(0.05)
    pids = [int(p.read_text()) for p in tmp_path.glob("[01]")]
    assert len(pids) == 2 and all(map(_alive, pids))
    proc.send_signal(signum)
    proc.communicate(timeout=60)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(map(_alive, pids)):
        time.sleep(0.05)
    assert not any(map(_alive, pids)), f"workers {pids} outlived their parent"


def test_the_handlers_come_back_after_the_block():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated) as caught, signals_as_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1)  # the handler raises here, in the main thread
    assert caught.value.signum == signal.SIGTERM
    assert isinstance(caught.value, KeyboardInterrupt)
    assert signal.getsignal(signal.SIGTERM) == before


def _open_hdf5_objects() -> int:
    import h5py

    return h5py.h5f.get_obj_count(h5py.h5f.OBJ_ALL, h5py.h5f.OBJ_ALL)


def test_a_shard_writer_stopped_while_it_opens_leaves_no_file_open(tmp_path, monkeypatch):
    # A signal that lands while a writer creates its datasets (its partial file exists, the
    # caller's `with` has not begun): HDF5 would close the file at exit, through Python's file
    # object after the interpreter is gone, and the process would end in SIGSEGV.
    import numpy as np

    import simgen.core.shards as shards

    def stop(*args, **kwargs):
        raise Terminated(signal.SIGTERM)

    monkeypatch.setattr(shards, "create_image_dataset", stop)
    path = tmp_path / "shard-00000.h5"
    before = _open_hdf5_objects()
    with pytest.raises(Terminated) as caught:  # kept: its traceback holds the writer's frame
        shards.ShardWriter(path, 2, np.tile(np.eye(3), (5, 1, 1)), 8, 8, {"formation": "circle"})
    assert caught.value.signum == signal.SIGTERM
    assert _open_hdf5_objects() == before
    assert list(tmp_path.iterdir()) == []


def test_a_corrupted_copy_stopped_while_it_opens_leaves_no_file_open(synthetic_dataset,
                                                                      tmp_path, monkeypatch):
    import simgen.corrupt.dataset as corrupt

    clean = synthetic_dataset("clean", frames=2, frames_per_shard=2)
    monkeypatch.setattr(corrupt, "_create_like", lambda *a, **k: (_ for _ in ()).throw(
        KeyboardInterrupt()))
    out = tmp_path / "noisy"
    out.mkdir()
    before = _open_hdf5_objects()
    with pytest.raises(KeyboardInterrupt):
        corrupt._CorruptedShardWriter(clean / "shard-00000.h5", out / "shard-00000.h5", {},
                                      keep_clean=False)
    assert _open_hdf5_objects() == before
    assert list(out.iterdir()) == []
