"""``simgen export hf --shard-index I --num-shards S``: slices of an export write their Parquet
files into the shared partial folder, the last one writes the card and moves the folder into
place, and any slicing gives the bytes of one whole export."""

from __future__ import annotations

import hashlib

import pytest

from simgen import cli

pytest.importorskip("datasets")


def _tree(folder) -> dict[str, str]:
    """sha256 of every file under ``folder``, hidden ones included, by relative name."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def clean(synthetic_dataset):
    return synthetic_dataset("clean", frames=10, frames_per_shard=2, height=32, width=40)


@pytest.fixture
def whole(clean, tmp_path, monkeypatch):
    (tmp_path / "whole").mkdir()
    monkeypatch.chdir(tmp_path / "whole")  # relative --out: the card names the folder as given
    assert cli.main(["export", "hf", str(clean), "--out", "hf", "--no-progress"]) == 0
    return _tree(tmp_path / "whole" / "hf")


@pytest.mark.parametrize("slices,order", [(2, (0, 1)), (3, (2, 0, 1)), (5, (4, 3, 2, 1, 0))])
def test_slices_compose_to_the_bytes_of_one_export(clean, whole, tmp_path, capsys, slices,
                                                   order, monkeypatch):
    folder = tmp_path / f"sliced-{slices}"
    folder.mkdir()
    monkeypatch.chdir(folder)
    for k, index in enumerate(order):
        capsys.readouterr()
        assert cli.main(["export", "hf", str(clean), "--out", "hf",
                         "--no-progress", "--shard-index", str(index), "--num-shards",
                         str(slices)]) == 0
        printed = capsys.readouterr().out
        last = k == len(order) - 1
        assert (folder / "hf").exists() == last, printed
        assert ("the last slice to finish" in printed) != last, printed
    assert sorted(p.name for p in folder.iterdir()) == ["hf"]  # no partial folder left
    assert _tree(folder / "hf") == whole


def test_a_whole_export_beside_unfinished_slices_is_refused(clean, tmp_path, capsys,
                                                            monkeypatch):
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    assert cli.main(["export", "hf", str(clean), "--out", "hf", "--no-progress",
                     "--shard-index", "0", "--num-shards", "2"]) == 0
    capsys.readouterr()
    assert cli.main(["export", "hf", str(clean), "--out", "hf", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "slices of an export are unfinished" in err, err
    # a slice of another slicing is refused too
    assert cli.main(["export", "hf", str(clean), "--out", "hf", "--no-progress",
                     "--shard-index", "1", "--num-shards", "3"]) == 2
    assert "slices of another export" in capsys.readouterr().err
    assert cli.main(["export", "hf", str(clean), "--out", "hf", "--no-progress",
                     "--shard-index", "1", "--num-shards", "2"]) == 0
    assert (tmp_path / "work" / "hf" / "README.md").is_file()


@pytest.mark.parametrize("flags,needle", [
    (["--shard-index", "2", "--num-shards", "2"], "--shard-index 2 must lie in 0..1"),
    (["--num-shards", "0"], "--num-shards 0 must lie in 1..100000"),
])
def test_a_slice_out_of_range_is_one_line(clean, tmp_path, capsys, flags, needle):
    assert cli.main(["export", "hf", str(clean), "--out", str(tmp_path / "hf"),
                     "--no-progress", *flags]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err
    assert not any(tmp_path.glob("*hf*"))
