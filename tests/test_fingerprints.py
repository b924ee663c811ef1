"""Fingerprints of small reference renders (issue 40): a drift on any host shows here.

Three small commands (a Filament render with instance labels, a classic render, a corrupted
copy) are rendered and compared with ``tests/fingerprints/reference.json``, made on the
developers' machine: geometry and labels (depth, seg, instance, the boxes, pose, K, time,
frame, the corruption codes) must have the reference's bytes (sha256 of each dataset's C-order
bytes, as ``dataset.json``'s ``arrays``); RGB, clean and corrupted, must stay within
:data:`RGB_TOLERANCE` of the reference's mean and coarse histogram, the bound
docs/determinism.md gives across hosts. A deliberate change of the scene, look or corruptions
changes the fingerprints: write them again with ``python tests/test_fingerprints.py --write``
(and say so in the commit).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from datetime import date
from pathlib import Path

import h5py
import numpy as np
import pytest

from simgen.core.dispatch import AVX512_TARGETS, DISPATCH_ENV

REFERENCE = Path(__file__).resolve().parent / "fingerprints" / "reference.json"
#: name -> the simgen command that makes it (``{root}``: the folder the datasets go to).
COMMANDS: dict[str, list[str]] = {
    "filament": ["render", "--formation", "circle", "--frames", "2", "--frames-per-shard", "1",
                 "--height", "48", "--width", "64", "--seed", "0", "--instances",
                 "--out", "{root}/filament", "--no-progress"],
    "classic": ["render", "--renderer", "classic", "--formation", "circle", "--frames", "2",
                "--frames-per-shard", "1", "--height", "48", "--width", "64", "--seed", "0",
                "--out", "{root}/classic", "--no-progress"],
    "noisy2": ["corrupt", "{root}/filament", "--noisy", "2", "--out", "{root}/noisy2",
               "--no-progress"],
}
#: Arrays compared within a tolerance (host-dependent: the harbour's textures and the
#: corruptions go through numpy's CPU-dispatched maths); every other array byte for byte.
TOLERANT = ("rgb", "rgb_clean")
#: How far RGB may move across hosts: the mean (0..255 levels) and each share of the
#: 16-bin histogram. Measured host to host: 1 level in about 1e-5 of the values (mean moves
#: < 1e-4 levels); the renderer race, 21 values by <= 16 levels; a look change of 0.7 EV
#: moves the mean by ~30 levels.
RGB_TOLERANCE = {"mean": 0.1, "histogram": 0.002}
BINS = 16


def make(root: Path, env: dict | None = None) -> None:
    """Run :data:`COMMANDS` into ``root``, in order, as a user runs them: numpy's dispatch
    left to the command (simgen.core.dispatch), ``env`` added to the environment."""
    base = {k: v for k, v in os.environ.items() if k != DISPATCH_ENV}
    for name, argv in COMMANDS.items():
        args = [a.replace("{root}", str(root)) for a in argv]
        proc = subprocess.run([sys.executable, "-m", "simgen", *args], capture_output=True,
                              text=True, timeout=600, env={**base, **(env or {})})
        assert proc.returncode == 0, f"{name}: simgen {' '.join(args)}\n{proc.stderr[-2000:]}"


def fingerprint(root: Path) -> dict:
    """dataset -> shard file -> array -> {"sha256"[, "mean", "histogram"]}."""
    out: dict = {}
    for name in COMMANDS:
        meta = json.loads((root / name / "dataset.json").read_text())
        shards = out[name] = {}
        for entry in meta["shards"]:
            arrays = shards[entry["file"]] = {}
            with h5py.File(root / name / entry["file"], "r") as f:
                for array, sha in sorted(entry["arrays"].items()):
                    arrays[array] = {"sha256": sha}
                    if array in TOLERANT:
                        values = f[array][()]
                        hist = np.bincount(values.ravel() // (256 // BINS), minlength=BINS)
                        arrays[array].update(
                            mean=round(float(values.mean()), 4),
                            histogram=[round(float(h), 6) for h in hist / values.size])
    return out


def differences(got: dict, want: dict) -> list[str]:
    """One line per array outside its bound (empty: the fingerprints agree)."""
    lines = []
    for name, shards in want.items():
        for shard, arrays in shards.items():
            have = got.get(name, {}).get(shard)
            if have is None:
                lines.append(f"{name}/{shard}: missing")
                continue
            for array in sorted(set(arrays) | set(have)):
                where = f"{name}/{shard}/{array}"
                if array not in have or array not in arrays:
                    side = "the reference" if array in arrays else "this render"
                    lines.append(f"{where}: only in {side}")
                    continue
                a, b = have[array], arrays[array]
                if array not in TOLERANT:
                    if a["sha256"] != b["sha256"]:
                        lines.append(f"{where}: sha256 {a['sha256'][:12]}... differs from the "
                                     f"reference's {b['sha256'][:12]}... (must be the same bytes)")
                    continue
                dmean = abs(a["mean"] - b["mean"])
                dhist = max(abs(x - y) for x, y in zip(a["histogram"], b["histogram"],
                                                       strict=True))
                if dmean > RGB_TOLERANCE["mean"] or dhist > RGB_TOLERANCE["histogram"]:
                    lines.append(f"{where}: mean {a['mean']} against {b['mean']}, histogram "
                                 f"share off by up to {dhist:.4f} (bounds {RGB_TOLERANCE})")
    return lines


def _record() -> dict:
    """What the reference was made with (for the reader of a failure)."""
    import mujoco

    from simgen.harbour.look import LOOK_REVISION

    return {"made": date.today().isoformat(), "machine": platform.processor() or "x86_64",
            "python": platform.python_version(), "mujoco": mujoco.__version__,
            "numpy": np.__version__, "look_revision": LOOK_REVISION,
            "commands": {k: "simgen " + " ".join(v) for k, v in COMMANDS.items()}}


@pytest.fixture(scope="module")
def renders(tmp_path_factory) -> Path:
    """:data:`COMMANDS` rendered here, as a user runs them."""
    from simgen.render.backend import filament_problem

    if filament_problem() is not None:
        pytest.skip(f"Filament cannot start here: {filament_problem()}")
    root = tmp_path_factory.mktemp("fingerprints")
    make(root, env={"SIMGEN_CACHE": str(root / "cache")})  # the harbour built here
    return root


def test_small_renders_match_the_committed_fingerprints(renders):
    want = json.loads(REFERENCE.read_text())
    problems = differences(fingerprint(renders), want["datasets"])
    assert not problems, (
        "the small reference renders drifted from tests/fingerprints/reference.json (made "
        f"{want['record']['made']}, look revision {want['record']['look_revision']}):\n"
        + "\n".join(problems) + "\nA deliberate change of scene, look or corruptions: "
        "python tests/test_fingerprints.py --write; otherwise see docs/determinism.md")


#: What makes an AVX-512 host compute as an AVX2-only host does (docs/determinism.md):
#: numpy's dispatch, ATen's and oneDNN's, lavapipe's and llvmpipe's JIT.
AVX2_HOST = {DISPATCH_ENV: AVX512_TARGETS, "GALLIUM_OVERRIDE_CPU_CAPS": "avx",
             "ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2"}


def _has_avx512() -> bool:
    try:
        return " avx512f " in Path("/proc/cpuinfo").read_text().replace("\n", " ")
    except OSError:
        return False


def _sha256s(root: Path) -> dict:
    return {(name, shard, array): a["sha256"] for name, shards in fingerprint(root).items()
            for shard, arrays in shards.items() for array, a in arrays.items()}


def _models(root: Path) -> dict[str, str]:
    """The harbours a run left in its model cache: entry name -> sha256 of the entry."""
    from simgen.core.files import sha256_file

    return {p.name: sha256_file(p) for p in sorted((root / "cache" / "models").glob("*.mjb"))}


def test_an_avx2_host_draws_the_same_bytes(renders, tmp_path):
    """The simgen command computes numpy's maths as an AVX2 host does, so this host drawing
    as one (every dispatcher switched down, the harbour built afresh) gives every array the
    same bytes, RGB and the corrupted RGB included, and builds the same harbour (its normal,
    roughness and sky textures differ in places under this host's own dispatch)."""
    if not _has_avx512():
        pytest.skip("this host has no AVX-512: the test above is already an AVX2 host's")
    make(tmp_path, env={**AVX2_HOST, "SIMGEN_CACHE": str(tmp_path / "cache")})
    ours, theirs = _sha256s(renders), _sha256s(tmp_path)
    assert ours.keys() == theirs.keys() and len(ours) > 20
    assert [key for key in ours if ours[key] != theirs[key]] == []
    assert len(_models(renders)) == 2 and _models(renders) == _models(tmp_path)


def test_the_bounds_catch_a_changed_value():
    want = json.loads(REFERENCE.read_text())["datasets"]
    got = json.loads(json.dumps(want))
    assert differences(got, want) == []
    got["filament"]["shard-00000.h5"]["depth"]["sha256"] = "0" * 64
    got["classic"]["shard-00000.h5"]["rgb"]["mean"] += 2 * RGB_TOLERANCE["mean"]
    lines = differences(got, want)
    assert len(lines) == 2
    assert any("filament/shard-00000.h5/depth" in ln for ln in lines)
    assert any("classic/shard-00000.h5/rgb" in ln for ln in lines)


def test_writer_hashes_what_the_file_holds(tmp_path):
    from simgen.core.shards import ShardWriter, array_sha256, shard_array_sha256s

    n, h, w, frames = 2, 6, 8, 3
    rng = np.random.default_rng(0)
    K = np.repeat(np.eye(3)[None], n, 0)
    path = tmp_path / "shard-00000.h5"
    with ShardWriter(path, frames, K, h, w, {"formation": "circle"}) as writer:
        for g in range(frames):
            writer.add_frame(rng.integers(0, 256, (n, h, w, 3), dtype=np.uint8),
                             rng.random((n, h, w), dtype=np.float32),
                             rng.integers(0, 9, (n, h, w), dtype=np.uint8),
                             np.repeat(np.eye(4)[None], n, 0), time=0.1 * g, frame=g)
        writer.finalize()
    assert writer.arrays == shard_array_sha256s(path)
    with h5py.File(path) as f:
        assert writer.arrays == {name: array_sha256(f[name][()]) for name in f}


def test_compare_names_the_arrays_that_differ(tmp_path, synthetic_dataset, capsys):
    import shutil

    from simgen import info
    from simgen.core.checks.audit import compare

    a = synthetic_dataset("a")
    b = tmp_path / "b"
    shutil.copytree(a, b)
    assert compare(a, b).same
    with h5py.File(b / "shard-00001.h5", "r+") as f:
        rgb = f["rgb"][()]
        rgb[0, 0, 0, 0, 0] ^= 4
        f["rgb"][...] = rgb
    result = compare(a, b)
    assert not result.same and [k for k, d in result.arrays.items() if not d.same] == ["rgb"]
    d = result.arrays["rgb"]
    assert (d.differing_shards, d.shards, d.differing, d.max_abs) == (1, 2, 1, 4.0)
    assert 40 < d.psnr < 200 and result.arrays["depth"].same
    args = argparse.Namespace(path=None, compare=[str(a), str(b)], json=True)
    assert info.main(args) == 1
    assert json.loads(capsys.readouterr().out)["arrays"]["rgb"]["differing_values"] == 1


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="write tests/fingerprints/reference.json")
    parser.add_argument("--write", action="store_true", required=True)
    parser.parse_args()
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        os.environ.setdefault("SIMGEN_CACHE", os.path.join(tmp, "cache"))
        make(Path(tmp))
        data = {"record": _record(), "tolerance": RGB_TOLERANCE,
                "datasets": fingerprint(Path(tmp))}
    REFERENCE.parent.mkdir(exist_ok=True)
    REFERENCE.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(f"wrote {REFERENCE}")
