"""``simgen corrupt --shard-index I --num-shards S``: slices of a corrupt job, with the render's
rules: each slice writes its own shards, the last to finish writes ``dataset.json``, and any
slicing gives the bytes of one whole run."""

from __future__ import annotations

import json

import pytest

from simgen import cli
from simgen.core.shards import sha256_file

CORRUPT = ["--noisy", "2", "--corruptions", "gaussian_noise,fog_3d,blackout", "--seed", "3",
           "--no-progress"]


def _fingerprint(folder) -> dict:
    out = {p.name: sha256_file(p) for p in sorted(folder.glob("shard-*.h5"))}
    out["dataset.json"] = (folder / "dataset.json").read_text()
    return out


@pytest.fixture
def clean(synthetic_dataset):
    return synthetic_dataset("clean", frames=10, frames_per_shard=2, height=32, width=40)


@pytest.fixture
def whole(clean, tmp_path):
    out = tmp_path / "whole"
    assert cli.main(["corrupt", str(clean), *CORRUPT, "--out", str(out)]) == 0
    return _fingerprint(out)


@pytest.mark.parametrize("slices,order", [(3, (0, 1, 2)), (2, (1, 0)), (5, (4, 2, 0, 3, 1))])
def test_slices_compose_to_the_bytes_of_one_run(clean, whole, tmp_path, capsys, slices, order):
    out = tmp_path / f"sliced-{slices}"
    for k, index in enumerate(order):
        argv = ["corrupt", str(clean), *CORRUPT, "--out", str(out), "--shard-index", str(index),
                "--num-shards", str(slices)]
        assert cli.main(argv) == 0
        printed = capsys.readouterr().out
        last = k == len(order) - 1
        assert (out / "dataset.json").exists() == last
        assert ("the last slice to finish" in printed) != last, printed
        mine = {p.name for p in out.glob("shard-*.h5")}
        assert {f"shard-{i:05d}.h5" for i in range(5) if i % slices == index} <= mine
    assert _fingerprint(out) == whole
    assert not list(out.glob(".simgen*.lock")) and not list(out.glob(".*.partial"))


def test_a_slice_again_is_refused_or_resumed(clean, tmp_path, capsys):
    out = tmp_path / "sliced"
    slice0 = ["corrupt", str(clean), *CORRUPT, "--out", str(out), "--shard-index", "0",
              "--num-shards", "2"]
    assert cli.main(slice0) == 0
    before = {p.name: sha256_file(p) for p in out.glob("shard-*.h5")}
    capsys.readouterr()
    assert cli.main(slice0) == 2  # its shards are there: --resume or --force
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--resume" in err, err
    assert cli.main([*slice0, "--resume"]) == 0
    assert {p.name: sha256_file(p) for p in out.glob("shard-*.h5")} == before


def test_a_whole_run_beside_slices_is_refused_without_resume(clean, whole, tmp_path, capsys):
    out = tmp_path / "sliced"
    assert cli.main(["corrupt", str(clean), *CORRUPT, "--out", str(out), "--shard-index", "1",
                     "--num-shards", "2"]) == 0
    capsys.readouterr()
    assert cli.main(["corrupt", str(clean), *CORRUPT, "--out", str(out)]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert cli.main(["corrupt", str(clean), *CORRUPT, "--out", str(out), "--resume"]) == 0
    assert _fingerprint(out) == whole


@pytest.mark.parametrize("flags,needle", [
    (["--shard-index", "2", "--num-shards", "2"], "--shard-index 2 must lie in 0..1"),
    (["--shard-index", "-1", "--num-shards", "2"], "--shard-index -1"),
    (["--num-shards", "0"], "--num-shards 0"),
])
def test_a_slice_out_of_range_is_one_line(clean, tmp_path, capsys, flags, needle):
    out = tmp_path / "noisy"
    assert cli.main(["corrupt", str(clean), *CORRUPT, "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err
    assert not out.exists()


def test_the_manifest_names_the_remake_command(clean, whole, tmp_path):
    meta = json.loads(whole["dataset.json"])
    assert meta["remake"].startswith("simgen corrupt {source} ") and "{out}" in meta["remake"]
    from simgen.core.checks.gate import remake_command

    assert remake_command(tmp_path / "x", meta).startswith(f"simgen corrupt {clean} --noisy 2")


@pytest.mark.parametrize("command", ["render", "corrupt"])
def test_a_slice_without_the_shared_folder_is_one_line(clean, tmp_path, capsys, command):
    out = tmp_path / "not-mounted" / "ds"
    argv = (["render", "--renderer", "classic", "--frames", "2", "--height", "24", "--width",
             "32"] if command == "render" else ["corrupt", str(clean), *CORRUPT])
    assert cli.main([*argv, "--out", str(out), "--shard-index", "1", "--num-shards", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"the folder {out.parent} does not exist here" in err, err
    assert not out.parent.exists()


def test_two_slices_ending_together_leave_one_valid_manifest(clean, whole, tmp_path):
    import subprocess
    import sys

    for attempt in range(3):
        out = tmp_path / f"together-{attempt}"
        argv = [sys.executable, "-m", "simgen", "corrupt", str(clean), *CORRUPT, "--out",
                str(out), "--num-shards", "2", "--shard-index"]
        procs = [subprocess.Popen([*argv, str(i)], stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for i in (0, 1)]
        for proc in procs:
            _, err = proc.communicate(timeout=300)
            assert proc.returncode == 0, err
        assert _fingerprint(out) == whole
        assert sorted(p.name for p in out.iterdir()) == sorted(
            [*(f"shard-{i:05d}.h5" for i in range(5)), "dataset.json"])
