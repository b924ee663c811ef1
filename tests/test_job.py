"""The dataset job (simgen/core/job.py): one writer per output folder, the cheap answer for a
dataset already complete, and clean-up; render and corrupt both go through it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from simgen import cli
from simgen.core.errors import BusyError, UsageError
from simgen.core.files import partial_path
from simgen.core.job import LOCK_NAME, DatasetJob, PlannedShard
from simgen.corrupt import CorruptSettings, corrupt_dataset
from simgen.corrupt.dataset import corrupted
from simgen.formations import FormationConfig
from simgen.render import RenderPlan, render_dataset
from simgen.render.dataset import rendered

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--renderer", "classic", "--frames", "1", "--height", "24", "--width", "32",
        "--no-progress"]


def _holder(out: Path, part: tuple[int, int] = (0, 1)) -> subprocess.Popen:
    """Another process that holds ``out``'s lock until its stdin closes (or it is killed)."""
    code = textwrap.dedent(f"""
        import sys
        from simgen.core.job import DatasetJob, PlannedShard
        shards = [PlannedShard("shard-00000.h5", 1), PlannedShard("shard-00001.h5", 1)]
        with DatasetJob({str(out)!r}, shards, part={part!r}):
            print("locked", flush=True)
            sys.stdin.readline()
    """)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=env)
    assert proc.stdout.readline().strip() == "locked"
    return proc


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err


def test_a_second_writer_is_refused_naming_the_holder(tmp_path, capsys, synthetic_dataset):
    clean = synthetic_dataset(height=32, width=32)
    out = tmp_path / "out"
    holder = _holder(out)
    try:
        assert cli.main(["render", *TINY, "--out", str(out)]) == 1
        err = _one_line_error(capsys)
        assert f"{out} is being written by another simgen process (PID {holder.pid})" in err
        assert cli.main(["corrupt", str(clean), "--noisy", "1", "--corruptions", "blackout",
                     "--out", str(out)]) == 1
        assert f"(PID {holder.pid})" in _one_line_error(capsys)
        assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing of theirs
    finally:
        holder.communicate("")
    assert not (out / LOCK_NAME).exists()  # a holder that finishes removes its lock


def test_the_lock_of_a_killed_process_is_taken_over(tmp_path, capsys, synthetic_dataset):
    clean = synthetic_dataset(height=32, width=32)
    out = tmp_path / "out"
    holder = _holder(out)
    holder.kill()
    holder.wait()
    assert (out / LOCK_NAME).read_text().strip() == str(holder.pid)  # left behind
    assert cli.main(["corrupt", str(clean), "--noisy", "1", "--corruptions", "blackout",
                     "--out", str(out)]) == 0
    assert (out / "dataset.json").is_file() and not (out / LOCK_NAME).exists()


def test_slices_write_side_by_side_but_not_beside_a_whole_job(tmp_path):
    out = tmp_path / "out"
    shards = [PlannedShard("shard-00000.h5", 1), PlannedShard("shard-00001.h5", 1)]
    holder = _holder(out, part=(0, 2))
    try:
        with DatasetJob(out, shards, part=(1, 2)) as job:  # the other slice: fine
            assert [s.name for s in job.todo] == ["shard-00001.h5"]
        with pytest.raises(BusyError, match=f"PID {holder.pid}"):
            DatasetJob(out, shards, part=(0, 2)).__enter__()  # the same slice
        with pytest.raises(BusyError, match=f"PID {holder.pid}"):
            DatasetJob(out, shards).__enter__()  # the whole dataset
    finally:
        holder.communicate("")


def test_an_error_removes_partials_lock_and_the_folders_it_made(tmp_path):
    out = tmp_path / "a" / "b" / "out"
    shards = [PlannedShard("shard-00000.h5", 1)]
    with pytest.raises(RuntimeError, match="boom"), DatasetJob(out, shards) as job:
        partial_path(out / job.todo[0].name).write_bytes(b"half a shard")
        raise RuntimeError("boom")
    assert not (tmp_path / "a").exists()
    # A folder that was there stays, empty as it was.
    (tmp_path / "kept").mkdir()
    with pytest.raises(KeyboardInterrupt), DatasetJob(tmp_path / "kept", shards):
        raise KeyboardInterrupt
    assert list((tmp_path / "kept").iterdir()) == []


def test_a_folder_of_other_files_is_refused_untouched(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match=r"holds files that are not a simgen dataset \(notes"):
        DatasetJob(out, [PlannedShard("shard-00000.h5", 1)], force=True).__enter__()
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_an_output_that_is_an_input_is_refused(tmp_path):
    with pytest.raises(UsageError, match="is the input dataset"):
        DatasetJob(tmp_path / "x", [], inputs=[tmp_path / "x"]).__enter__()


def test_a_complete_render_is_a_cheap_no_op(tmp_path, monkeypatch):
    config = FormationConfig(frames=1, height=24, width=32)
    plan = RenderPlan(formation=config, frames_per_shard=1, out=tmp_path / "r",
                      renderer="classic")
    assert rendered(plan) is None
    meta = render_dataset(plan, progress=False)
    assert rendered(plan) == meta
    stamp = (plan.out / "dataset.json").stat().st_mtime_ns

    def no(*args, **kwargs):
        raise AssertionError("a complete dataset was read or rendered again")

    monkeypatch.setattr("simgen.render.dataset.FrameSource", no)
    monkeypatch.setattr("simgen.core.job.sha256_file", no)
    assert render_dataset(plan, resume=True, progress=False) == meta
    assert (plan.out / "dataset.json").stat().st_mtime_ns == stamp
    other = RenderPlan(formation=FormationConfig(frames=1, height=24, width=32, seed=1),
                       frames_per_shard=1, out=plan.out, renderer="classic")
    assert rendered(other) is None  # another seed: not this dataset
    with pytest.raises(UsageError, match="was made with other settings"):
        render_dataset(other, resume=True, progress=False)
    with pytest.raises(UsageError, match="already holds a dataset; add --force"):
        render_dataset(plan, progress=False)  # without --resume: refused, as ever


def test_a_complete_corrupted_copy_is_a_cheap_no_op(tmp_path, synthetic_dataset, monkeypatch):
    clean = synthetic_dataset(height=32, width=32)
    out = tmp_path / "noisy"
    settings = CorruptSettings(noisy=1, corruptions=("blackout",))
    meta = corrupt_dataset(clean, out, settings)
    assert corrupted(clean, out, settings) == meta
    monkeypatch.setattr("simgen.corrupt.dataset._check_input", lambda *a: 1 / 0)
    assert corrupt_dataset(clean, out, settings, resume=True) == meta
    assert corrupted(clean, out, CorruptSettings(noisy=2, corruptions=("blackout",))) is None
    monkeypatch.undo()
    # The clean source made again (another seed, same files): the copy is no longer its copy.
    synthetic_dataset(height=32, width=32, seed=1)
    assert corrupted(clean, out, settings) is None
    with pytest.raises(UsageError, match="was made with other settings"):
        corrupt_dataset(clean, out, settings, resume=True)
    again = corrupt_dataset(clean, out, settings, force=True)
    assert json.loads((out / "dataset.json").read_text()) == again
    assert corrupted(clean, out, settings) == again
