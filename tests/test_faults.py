"""Fault injection: damaged, missing and foreign shards, hand-edited dataset.json, a full disk,
killed workers and processes. Each case asserts the exit status, the one-line message and what
is left on disk; interrupted runs finish with --resume, byte for byte."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from simgen import cli
from simgen.core.files import GuardedFile
from simgen.core.shards import sha256_file

RENDER = ["--renderer", "classic", "--frames", "4", "--frames-per-shard", "2", "--height", "32",
          "--width", "40", "--no-progress"]
READERS = {  # command -> argv for a dataset DIR (the output, where there is one, under DIR-out)
    "corrupt": lambda d: ["corrupt", str(d), "--noisy", "1", "--out", f"{d}-out"],
    "overlap": lambda d: ["overlap", str(d), "--json"],
    "preview": lambda d: ["preview", str(d), "--out", f"{d}-out.png"],
}


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("faults") / "clean"
    assert cli.main(["render", *RENDER, "--out", str(out)]) == 0
    return out


@pytest.fixture
def copy(clean, tmp_path) -> Path:
    """A fresh copy of the clean dataset to damage."""
    return Path(shutil.copytree(clean, tmp_path / "data"))


def shas(directory: Path) -> dict[str, str]:
    return {p.name: sha256_file(p) for p in sorted(directory.glob("shard-*.h5"))}


def one_line_error(capsys, command: str) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"simgen {command}: error: "), err
    return lines[0]


def assert_refused(capsys, d: Path, command: str, *expected: str) -> str:
    assert cli.main(READERS[command](d)) == 2
    line = one_line_error(capsys, command)
    for text in expected:
        assert text in line, line
    assert not Path(f"{d}-out").exists() and not Path(f"{d}-out.png").exists()
    return line


def flip(path: Path, offset: int, length: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset:offset + length] = bytes(b ^ 0xFF for b in data[offset:offset + length])
    path.write_bytes(bytes(data))


# ---------------------------------------------------------------------------------------------
# Damaged input: every reading command refuses it up front, in one line, with the remedy


@pytest.mark.parametrize("command", sorted(READERS))
def test_truncated_shard(copy, capsys, command):
    shard = copy / "shard-00001.h5"
    shard.write_bytes(shard.read_bytes()[: shard.stat().st_size // 2])
    line = assert_refused(capsys, copy, command, str(shard), "truncated or damaged",
                          "delete it, then remake it with: simgen render --formation circle")
    assert f"--out {copy} --resume" in line and "--renderer classic" in line


@pytest.mark.parametrize("command", sorted(READERS))
def test_flipped_superblock(copy, capsys, command):
    flip(copy / "shard-00000.h5", 0, 16)
    assert_refused(capsys, copy, command, "shard-00000.h5", "truncated or damaged")


@pytest.mark.parametrize("command", sorted(READERS))
def test_missing_shard(copy, capsys, command):
    (copy / "shard-00001.h5").unlink()
    assert_refused(capsys, copy, command, "shard-00001.h5: missing", "--resume")


@pytest.mark.parametrize("command", sorted(READERS))
def test_shard_of_another_dataset(copy, tmp_path, capsys, command):
    other = tmp_path / "other"
    assert cli.main(["render", *RENDER, "--seed", "1", "--out", str(other)]) == 0
    shutil.copy(other / "shard-00001.h5", copy / "shard-00001.h5")
    assert_refused(capsys, copy, command, "shard-00001.h5: seed 1 but dataset.json says 0",
                   "a shard of another dataset")


@pytest.mark.parametrize("command", sorted(READERS))
def test_dataset_json_edited_by_hand(copy, capsys, command):
    meta = json.loads((copy / "dataset.json").read_text())
    meta["frames"] = 5
    (copy / "dataset.json").write_text(json.dumps(meta))
    assert_refused(capsys, copy, command, "says 5 frames but its shards hold 4")
    (copy / "dataset.json").write_text("{ not json")
    assert_refused(capsys, copy, command, "dataset.json: not valid JSON")


def _flip_in_rgb_chunk(shard: Path) -> None:
    import h5py

    with h5py.File(shard) as f:
        offset = f["rgb"].id.get_chunk_info(0).byte_offset
    flip(shard, offset + 64, 256)


def test_flipped_data_chunk_is_caught_by_sha256(copy, capsys):
    _flip_in_rgb_chunk(copy / "shard-00000.h5")
    # corrupt checks every sha256 before it writes anything
    assert_refused(capsys, copy, "corrupt", "shard-00000.h5: sha256", "delete it, then remake")
    # overlap reads only the poses: fine without --verify, refused with it
    assert cli.main(READERS["overlap"](copy)) == 0
    capsys.readouterr()
    assert cli.main([*READERS["overlap"](copy), "--verify"]) == 2
    assert "sha256 differs from dataset.json" in one_line_error(capsys, "overlap")
    # preview reads the damaged image: one line, no traceback
    assert cli.main(READERS["preview"](copy)) == 2
    line = one_line_error(capsys, "preview")
    assert "damaged, a read failed (frame 0)" in line and "delete it, then remake" in line
    assert not Path(f"{copy}-out.png").exists()


def test_info_reports_a_truncated_shard_as_a_problem(copy, capsys):
    shard = copy / "shard-00001.h5"
    shard.write_bytes(shard.read_bytes()[:1000])
    assert cli.main(["info", str(copy)]) == 1
    out = capsys.readouterr()
    assert "Traceback" not in out.err + out.out and "shard-00001.h5" in out.out + out.err


# ---------------------------------------------------------------------------------------------
# A full disk: one line, the partial file removed, complete shards kept, --resume finishes


@pytest.fixture
def fill_disk_after(monkeypatch):
    """``fill_disk_after(n)``: from now on GuardedFile writes fail with ENOSPC once n more
    bytes are written (``monkeypatch.undo()`` frees the disk)."""

    def fill(budget: int) -> None:
        left = [budget]
        real = GuardedFile.write

        def write(self, data):
            left[0] -= len(memoryview(data))
            if left[0] < 0 and self.error is None:
                self.error = OSError(errno.ENOSPC, "No space left on device")
            return real(self, data) if self.error is None else len(memoryview(data))

        monkeypatch.setattr(GuardedFile, "write", write)

    return fill


def test_render_out_of_space_then_resume(clean, tmp_path, capsys, fill_disk_after, monkeypatch):
    out = tmp_path / "full"
    fill_disk_after(int((clean / "shard-00000.h5").stat().st_size * 1.5))
    assert cli.main(["render", *RENDER, "--out", str(out)]) == 1
    line = one_line_error(capsys, "render")
    assert f"no space left writing {out / 'shard-00001.h5'}" in line and "--resume" in line
    assert sorted(p.name for p in out.iterdir()) == ["shard-00000.h5"]  # no partial, no json
    monkeypatch.undo()
    assert cli.main(["render", *RENDER, "--out", str(out), "--resume"]) == 0
    assert shas(out) == shas(clean)


def test_corrupt_out_of_space_then_resume(clean, tmp_path, capsys, fill_disk_after,
                                          monkeypatch):
    reference, out = tmp_path / "reference", tmp_path / "full"
    args = ["corrupt", str(clean), "--noisy", "2"]
    assert cli.main([*args, "--out", str(reference)]) == 0
    fill_disk_after(int((reference / "shard-00000.h5").stat().st_size * 1.5))
    assert cli.main([*args, "--out", str(out)]) == 1
    line = one_line_error(capsys, "corrupt")
    assert "no space left writing" in line and "shard-00001.h5" in line
    assert sorted(p.name for p in out.iterdir()) == ["shard-00000.h5"]
    monkeypatch.undo()
    assert cli.main([*args, "--out", str(out), "--resume"]) == 0
    assert shas(out) == shas(reference)


def test_a_render_that_cannot_fit_is_refused_up_front(tmp_path, capsys, monkeypatch):
    import simgen.core.files

    monkeypatch.setattr(simgen.core.files, "free_bytes", lambda path: 10_000)
    out = tmp_path / "big"
    assert cli.main(["render", *RENDER, "--out", str(out)]) == 1
    line = one_line_error(capsys, "render")
    assert "not enough space for 2 shard(s)" in line and "0.0 MB are free" in line
    assert not out.exists()


def _can_mount_tmpfs(path: Path) -> bool:
    path.mkdir()
    ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=14m", "tmpfs", str(path)],
                        capture_output=True).returncode == 0
    return ok


def test_a_real_full_tmpfs_gives_one_line_not_a_crash(tmp_path):
    mnt = tmp_path / "tmpfs"
    if os.geteuid() != 0 or not _can_mount_tmpfs(mnt):
        pytest.skip("mounting a tmpfs needs root")
    try:
        # One 20-frame shard of about 30 MB: past the up-front estimate, full while writing.
        cmd = [sys.executable, "-m", "simgen", "render", "--renderer", "classic", "--frames",
               "20", "--frames-per-shard", "20", "--out", str(mnt / "c"), "--no-progress"]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 1, proc.stderr
        assert proc.stderr.count("\n") == 1 and "no space left writing" in proc.stderr
        assert not list(mnt.glob("c/.*partial"))
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


# ---------------------------------------------------------------------------------------------
# Killed workers and processes: named, cleaned up, --resume completes byte for byte


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        out += [int(c) for c in text]
    return out


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _wait_for(predicate, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout:
            raise AssertionError("timed out")
        time.sleep(0.05)


SLOW = ["--renderer", "classic", "--frames", "12", "--frames-per-shard", "2", "--height", "32",
        "--width", "40", "--no-progress"]


@pytest.fixture(scope="module")
def slow_reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "ref"
    assert cli.main(["render", *SLOW, "--out", str(out)]) == 0
    return out


def test_a_killed_render_worker_is_named_and_resume_completes(slow_reference, tmp_path):
    out = tmp_path / "killed-worker"
    cmd = [sys.executable, "-m", "simgen", "render", *SLOW, "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: (out / "shard-00000.h5").exists() or proc.poll() is not None)
    workers = [c for c in _children(proc.pid) if "spawn_main" in _cmdline(c)]
    assert workers, "no worker process found"
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "killed by SIGKILL" in lines[0] and "--resume" in lines[0], err
    assert not list(out.glob(".*partial")) and not (out / "dataset.json").exists()
    assert cli.main(["render", *SLOW, "--out", str(out), "--resume"]) == 0
    assert shas(out) == shas(slow_reference)


@pytest.mark.parametrize("after_shards", [0, 2])
def test_a_killed_render_resumes_byte_for_byte(slow_reference, tmp_path, after_shards):
    out = tmp_path / f"killed-{after_shards}"
    cmd = [sys.executable, "-m", "simgen", "render", *SLOW, "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for(lambda: len(list(out.glob("shard-*.h5"))) >= after_shards
              and any(out.glob(".*partial")) or proc.poll() is not None)
    proc.kill()
    proc.wait()
    assert not (out / "dataset.json").exists()
    assert cli.main(["render", *SLOW, "--out", str(out), "--resume"]) == 0
    assert shas(out) == shas(slow_reference) and not list(out.glob(".*partial"))


def test_a_killed_corrupt_resumes_byte_for_byte(slow_reference, tmp_path):
    reference, out = tmp_path / "reference", tmp_path / "killed"
    args = ["corrupt", str(slow_reference), "--noisy", "2"]
    assert cli.main([*args, "--out", str(reference)]) == 0
    cmd = [sys.executable, "-m", "simgen", *args, "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for(lambda: (out / "shard-00001.h5").exists() or proc.poll() is not None)
    proc.kill()
    proc.wait()
    assert cli.main([*args, "--out", str(out), "--resume"]) == 0
    assert shas(out) == shas(reference) and not list(out.glob(".*partial"))


# ---------------------------------------------------------------------------------------------
# Training on damaged data: refused up front, or stopped naming shard, frame and camera with
# the last checkpoint kept; --resume continues once the shard is replaced

TRAIN = ["--model", "mp", "--task", "both", "--width-mult", "0.25", "--feature-channels", "16",
         "--decoder-channels", "8,8,8,8,8", "--batch-size", "1", "--val-fraction", "0",
         "--test-fraction", "0", "--device", "cpu", "--workers", "0", "--no-progress"]


def test_train_refuses_a_truncated_shard_and_leaves_nothing(copy, tmp_path, capsys):
    pytest.importorskip("torch")
    shard = copy / "shard-00001.h5"
    shard.write_bytes(shard.read_bytes()[: shard.stat().st_size // 2])
    run = tmp_path / "run"
    assert cli.main(["train", "--data", str(copy), "--out", str(run), *TRAIN]) == 2
    line = one_line_error(capsys, "train")
    assert "shard-00001.h5: cannot be read as HDF5, truncated or damaged" in line
    assert not run.exists()


def test_a_damaged_chunk_stops_training_and_resume_continues(copy, tmp_path, capsys):
    pytest.importorskip("torch")
    run = tmp_path / "run"
    args = ["train", "--data", str(copy), "--out", str(run), *TRAIN]
    assert cli.main([*args, "--epochs", "1"]) == 0
    capsys.readouterr()
    good = (copy / "shard-00000.h5").read_bytes()
    _flip_in_rgb_chunk(copy / "shard-00000.h5")
    last = (run / "last.pt").read_bytes()
    assert cli.main([*args, "--epochs", "2", "--resume"]) == 2
    line = one_line_error(capsys, "train")
    assert "shard-00000.h5: damaged, a read failed (frame 0, camera 0 (rgb))" in line, line
    assert "epoch 2" in line and "last.pt keeps epoch 1" in line and "--resume" in line
    assert (run / "last.pt").read_bytes() == last
    (copy / "shard-00000.h5").write_bytes(good)  # the shard replaced
    assert cli.main([*args, "--epochs", "2", "--resume"]) == 0
    lines = (run / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(ln)["epoch"] for ln in lines] == [1, 2]


def test_a_run_that_failed_before_its_first_checkpoint_does_not_block(copy, tmp_path, capsys):
    pytest.importorskip("torch")
    run = tmp_path / "run"
    args = ["train", "--data", str(copy), "--out", str(run), *TRAIN, "--epochs", "1"]
    good = (copy / "shard-00000.h5").read_bytes()
    _flip_in_rgb_chunk(copy / "shard-00000.h5")
    assert cli.main(args) == 2
    assert "no checkpoint was written" in one_line_error(capsys, "train")
    (copy / "shard-00000.h5").write_bytes(good)
    assert cli.main(args) == 0 and (run / "last.pt").is_file()


def test_a_full_disk_while_checkpointing_keeps_the_last_checkpoint(copy, tmp_path, capsys,
                                                                  monkeypatch):
    torch = pytest.importorskip("torch")
    run = tmp_path / "run"
    args = ["train", "--data", str(copy), "--out", str(run), *TRAIN]
    assert cli.main([*args, "--epochs", "1"]) == 0
    capsys.readouterr()
    last = (run / "last.pt").read_bytes()
    real_save = torch.save

    def full(obj, f, *a, **k):
        real_save(obj, f, *a, **k)  # half written, then the disk is full
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(torch, "save", full)
    assert cli.main([*args, "--epochs", "2", "--resume"]) == 1
    line = one_line_error(capsys, "train")
    assert f"no space left writing {run / 'last.pt'}" in line and "--resume" in line
    assert (run / "last.pt").read_bytes() == last and not list(run.glob(".*partial"))
