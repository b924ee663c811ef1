"""simgen info: fresh datasets pass, each deliberately broken one is named by file and field."""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest

from simgen.cli import main as cli_main
from simgen.core.checks.audit import inspect
from simgen.core.conventions import CLASS_INDEX
from simgen.core.files import write_json_atomic
from simgen.core.shards import read_dataset_json, sha256_file

BROKEN = "shard-00001.h5"


def resign(data):
    """Rewrite dataset.json's sha256s, so a test sees only the fault it made on purpose."""
    meta = read_dataset_json(data)
    for s in meta["shards"]:
        s["sha256"] = sha256_file(data / s["file"])
    write_json_atomic(data / "dataset.json", meta)


def run_info(path, capsys) -> tuple[int, list[str]]:
    status = cli_main(["info", str(path)])
    out = capsys.readouterr()
    return status, out.out.splitlines() + out.err.splitlines()


def problem_lines(lines: list[str], field: str) -> list[str]:
    return [line for line in lines if f"{BROKEN}: {field}:" in line]


def test_fresh_dataset_is_valid_with_summary(synthetic_dataset, capsys):
    data = synthetic_dataset(frames=5, frames_per_shard=2)
    status, lines = run_info(data, capsys)
    assert status == 0, lines
    text = "\n".join(lines)
    assert "circle" in text and "5 in 3 shard(s)" in text and "24 x 32 px" in text
    assert "ground" in text and "container" in text and "none (clean data)" in text
    assert lines[-1] == "valid: every schema check passed"
    shares = inspect(data).summary["class_shares"]
    assert sum(shares.values()) == pytest.approx(1.0) and shares["ground"] > 0.9


def test_lone_shard_and_json_output(synthetic_dataset, capsys):
    data = synthetic_dataset()
    assert cli_main(["info", str(data / BROKEN), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["valid"] and out["frames"] == 2 and out["num_cameras"] == 5 and not out["problems"]


def test_truncated_file(synthetic_dataset, capsys):
    data = synthetic_dataset()
    path = data / BROKEN
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    status, lines = run_info(data, capsys)
    assert status == 1
    assert problem_lines(lines, "sha256")
    assert any("truncated" in line for line in problem_lines(lines, "file")), lines


def test_missing_dataset(synthetic_dataset, capsys):
    data = synthetic_dataset()
    with h5py.File(data / BROKEN, "a") as f:
        del f["seg"]
    resign(data)
    status, lines = run_info(data, capsys)
    assert status == 1
    assert problem_lines(lines, "seg") == [f"{data / BROKEN}: seg: missing dataset"]
    assert "INVALID: 1 problem(s):" in lines


def test_wrong_dtype(synthetic_dataset, capsys):
    data = synthetic_dataset()
    with h5py.File(data / BROKEN, "a") as f:
        depth = f["depth"][()].astype(np.float64)
        del f["depth"]
        f.create_dataset("depth", data=depth)
    resign(data)
    status, lines = run_info(data, capsys)
    assert status == 1
    assert problem_lines(lines, "depth") == [
        f"{data / BROKEN}: depth: dtype float64, expected float32"]


def test_changed_bytes_break_the_sha256(synthetic_dataset, capsys):
    data = synthetic_dataset()
    path = data / BROKEN
    raw = bytearray(path.read_bytes())
    middle = len(raw) // 2
    raw[middle : middle + 8] = bytes(b ^ 0xFF for b in raw[middle : middle + 8])
    path.write_bytes(bytes(raw))
    status, lines = run_info(data, capsys)
    assert status == 1
    (line,) = problem_lines(lines, "sha256")
    assert "differs from dataset.json" in line


@pytest.mark.parametrize("field, damage, message", [
    ("pose", lambda f: f["pose"].__setitem__((0, 1, 0, 0), 2.0), "not orthonormal"),
    ("depth", lambda f: f["depth"].__setitem__((1, 0, 0, 0), np.nan), "1 NaN/inf pixel(s)"),
    ("depth", lambda f: f["seg"].__setitem__((0, 2, 3), CLASS_INDEX["sky"]),
     "sky pixel(s) with depth != 0"),
    ("seg", lambda f: f["seg"].__setitem__((0, 0, 0, 0), 99), "class index >= 11"),
    ("K", lambda f: f["K"].__setitem__((0, 0, 0), 1.0), "differ from the pinhole"),
    ("frame", lambda f: f["frame"].__setitem__(0, 7), "consecutive"),
    ("attr fovy_deg", lambda f: f.attrs.__delitem__("fovy_deg"), "missing"),
    ("attr formation", lambda f: f.attrs.__setitem__("formation", "pose"),
     "dataset.json says 'circle'"),
])
def test_content_faults_are_named(synthetic_dataset, capsys, field, damage, message):
    data = synthetic_dataset()
    with h5py.File(data / BROKEN, "a") as f:
        damage(f)
    resign(data)
    status, lines = run_info(data, capsys)
    assert status == 1
    found = problem_lines(lines, field)
    assert found and message in found[0], lines


def test_corrupted_dataset_needs_all_corruption_fields(synthetic_dataset, capsys, tmp_path):
    from test_preview import corrupt_copy

    clean = synthetic_dataset()
    noisy = corrupt_copy(clean, tmp_path / "noisy2", keep_clean=False)
    status, lines = run_info(noisy, capsys)
    assert status == 0, lines
    assert any("gaussian_noise 4, motion_blur 4" in line for line in lines)
    with h5py.File(noisy / BROKEN, "a") as f:
        del f["severity"]
        f["corruption"][0, 4] = 2  # a camera that is not noisy
    resign(noisy)
    status, lines = run_info(noisy, capsys)
    assert status == 1
    assert problem_lines(lines, "severity") == [
        f"{noisy / BROKEN}: severity: missing dataset (required in a corrupted shard)"]


def test_dataset_json_faults(synthetic_dataset, capsys):
    data = synthetic_dataset()
    meta = read_dataset_json(data)
    meta["frames"] = 99
    write_json_atomic(data / "dataset.json", meta)
    (data / BROKEN).unlink()
    status, lines = run_info(data, capsys)
    assert status == 1
    assert (f"{data / 'dataset.json'}: frames: says 99 frames but its shards hold 4; it was "
            "edited by hand") in lines
    assert f"{data / BROKEN}: file: listed in dataset.json but missing" in lines


def test_not_a_dataset_is_exit_2(tmp_path, capsys):
    assert cli_main(["info", str(tmp_path / "nowhere")]) == 2
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    assert cli_main(["info", str(text)]) == 2
    shutil.copy(text, tmp_path / "shard-00000.h5")
    assert cli_main(["info", str(tmp_path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3 and all(line.startswith("simgen info: error:") for line in err)
    assert "missing dataset.json" in err[2] and "--resume" in err[2]


def test_every_manifest_problem_is_listed_and_no_unsafe_shard_is_opened(synthetic_dataset,
                                                                       tmp_path, capsys):
    """The full audit lists each bad key with its value; entries that are not plain names in
    the folder are never opened (here the file outside would parse as a valid shard)."""
    data = synthetic_dataset()
    meta = read_dataset_json(data)
    shutil.copy(data / BROKEN, tmp_path / "outside.h5")
    meta.update(seed="zero", height=-3)
    meta["shards"][1]["file"] = "../outside.h5"
    write_json_atomic(data / "dataset.json", meta)
    status, lines = run_info(data, capsys)
    assert status == 1
    manifest = str(data / "dataset.json")
    assert f'{manifest}: seed: "zero": expected an integer in 0..{2**63 - 1}' in lines
    assert f"{manifest}: height: -3: expected an integer in 1..8192" in lines
    assert any(line.startswith(f"{manifest}: shards[1]: file \"../outside.h5\": not a plain "
                               "file name") for line in lines), lines
    assert not any("outside.h5:" in line and line.startswith(str(tmp_path / "outside"))
                   for line in lines)


def test_external_storage_is_named_and_not_read(synthetic_dataset, tmp_path, capsys):
    data = synthetic_dataset()
    raw = tmp_path / "raw.bin"
    with h5py.File(data / BROKEN, "r+") as f:
        depth = f["depth"][()]
        raw.write_bytes(depth.tobytes())
        del f["depth"]
        f.create_dataset("depth", shape=depth.shape, dtype=depth.dtype,
                         external=[(str(raw), 0, depth.nbytes)])
    resign(data)
    status, lines = run_info(data, capsys)
    assert status == 1
    [line] = problem_lines(lines, "depth")
    assert "stored in external file(s)" in line and str(raw) in line
    assert not any("NaN" in line or "sky pixel" in line for line in problem_lines(lines, "depth"))
