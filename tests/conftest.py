"""Shared fixtures.

``synthetic_dataset`` writes a small dataset through the real shard writer without rendering:
cameras on a ring look down at the plane z = 0, so depth is exact ground-plane geometry
(``depth = -h / d_z`` per ray), seg is ``ground`` with a ``container`` square and sky above the
horizon, and rgb is a deterministic pattern. Tests of corrupt, info, preview and the trainer use
it when they need schema-correct shards fast; tests that need real renders use ``simgen.render``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from simgen.core.dispatch import pin_numpy_dispatch

# numpy's dispatch as the simgen command pins it, so the library's renders in this process
# have the bytes of the command's (simgen.core.dispatch); set before numpy is imported.
pin_numpy_dispatch()

import h5py  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from simgen.render.backend import select_gl_backend  # noqa: E402

# The GL backend is chosen where the CLI chooses it, before anything imports mujoco.
select_gl_backend()

from simgen import __version__  # noqa: E402
from simgen.core.conventions import CLASS_INDEX, CLASS_NAMES, intrinsics  # noqa: E402
from simgen.core.schema import LENS_SCHEMA_VERSION  # noqa: E402
from simgen.core.shards import ShardWriter, sha256_file, shard_name, write_dataset_json  # noqa: E402


def _look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera-to-world pose (OpenCV axes) at ``eye`` looking at ``target``, world z up."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], axis=1)
    pose[:3, 3] = eye
    return pose


def write_synthetic_dataset(
    out: Path,
    frames: int = 4,
    frames_per_shard: int = 2,
    cameras: int = 5,
    height: int = 24,
    width: int = 32,
    fovy_deg: float = 90.0,
    seed: int = 0,
    formation: str = "circle",
    noisy_cameras: int = 0,
    lens=None,
) -> Path:
    """Write a schema-correct dataset of ground-plane views to ``out`` and return it.

    With ``noisy_cameras=n`` the shards also carry what ``simgen corrupt`` adds (``noisy``,
    ``corruption``, ``severity`` with the first n cameras flagged in every frame, and the
    corruption attrs); the images themselves are not perturbed.

    With ``lens`` (a :class:`simgen.core.lens.Lens`) every pixel sees along its distorted ray
    (:meth:`~simgen.core.lens.Lens.rays`), so depth is the exact z-depth of the same poses
    seen through that lens, and the shard writer records it (attr ``lens``, dataset
    ``distortion``).
    """
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    K = np.repeat(intrinsics(fovy_deg, height, width)[None], cameras, axis=0)
    Kinv = np.linalg.inv(K[0])
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ Kinv.T  # (H, W, 3), z = 1
    if lens is not None:
        rays = np.concatenate([lens.rays(K[0], height, width), np.ones((height, width, 1))],
                              axis=-1)  # (H, W, 3), z = 1, through the lens
    attrs = {
        "formation": formation, "num_cameras": cameras, "height": height, "width": width,
        "fovy_deg": fovy_deg, "seed": seed, "class_names": list(CLASS_NAMES),
        "scene": {"synthetic": True}, "simgen_version": __version__, "mujoco_version": "none",
    }
    shards = []
    num_shards = -(-frames // frames_per_shard)
    for s in range(num_shards):
        n = min(frames_per_shard, frames - s * frames_per_shard)
        path = out / shard_name(s)
        with ShardWriter(path, n, K, height, width, {**attrs, "shard_index": s},
                         lens=lens) as w:
            for f in range(n):
                g = s * frames_per_shard + f
                centre = np.array([0.5 * g, 0.0, 0.0])
                rgb = np.empty((cameras, height, width, 3), np.uint8)
                depth = np.zeros((cameras, height, width), np.float32)
                seg = np.full((cameras, height, width), CLASS_INDEX["sky"], np.uint8)
                pose = np.empty((cameras, 4, 4))
                for i in range(cameras):
                    a = 2 * np.pi * i / cameras
                    eye = centre + [8 * np.cos(a), 8 * np.sin(a), 10.0 + i]
                    pose[i] = _look_at(eye, centre + [2 * np.cos(a), 2 * np.sin(a), 0.0])
                    d = rays @ pose[i][:3, :3].T  # (H, W, 3) world ray per unit z-depth
                    z = np.where(d[..., 2] < -1e-6, -eye[2] / np.minimum(d[..., 2], -1e-6), 0.0)
                    ground = z > 0
                    hit = eye + d * z[..., None]
                    depth[i] = z.astype(np.float32)
                    seg[i][ground] = CLASS_INDEX["ground"]
                    box = ground & (np.abs(hit[..., 0] - centre[0]) < 2) & (np.abs(hit[..., 1]) < 2)
                    seg[i][box] = CLASS_INDEX["container"]
                    checker = ((np.floor(hit[..., 0]) + np.floor(hit[..., 1])) % 2) * 80
                    rgb[i, ..., 0] = np.where(ground, 90 + checker, 150)
                    rgb[i, ..., 1] = np.where(ground, 90 + checker, 190)
                    rgb[i, ..., 2] = np.where(box, 200, np.where(ground, 80, 240))
                    noise = rng.integers(0, 20, size=(height, width, 3))
                    rgb[i] = np.clip(rgb[i].astype(int) + noise, 0, 255).astype(np.uint8)
                w.add_frame(rgb, depth, seg, pose, time=g / 10.0, frame=g)
            sha = w.finalize()
        if noisy_cameras:
            _mark_noisy(path, n, cameras, noisy_cameras)
            sha = sha256_file(path)
        shards.append({"file": path.name, "frames": n, "sha256": sha})
    meta = {
        "formation": formation, "seed": seed, "num_cameras": cameras, "height": height,
        "width": width, "class_names": list(CLASS_NAMES),
    }
    if noisy_cameras:
        meta.update(noisy_cameras=noisy_cameras, corruption_mode="first-n", source=str(out))
    if lens is not None and lens.model != "pinhole":
        meta["schema_version"] = LENS_SCHEMA_VERSION
    write_dataset_json(out, meta, shards)
    return out


def _mark_lens(path: Path, lens, cameras: int) -> None:
    """Record ``lens`` in a shard as ``simgen render --lens`` does: attr ``lens``, dataset
    ``distortion`` (N, 5) or (N, 4) float64."""
    with h5py.File(path, "r+") as f:
        f.attrs["lens"] = lens.model
        if lens.model != "pinhole":
            f.attrs["schema_version"] = LENS_SCHEMA_VERSION
            f.create_dataset("distortion", data=np.repeat(lens.opencv()[None], cameras, axis=0))


def mark_lens(directory: Path, lens) -> Path:
    """Record ``lens`` in every shard of a dataset (its images left as they are) and its
    shards' new sha256 in ``dataset.json``: the readers' view of a lens shard, for tests of
    what a reader does with the lens rather than with distorted pixels."""
    meta = json.loads((directory / "dataset.json").read_text())
    for entry in meta["shards"]:
        path = directory / entry["file"]
        with h5py.File(path, "r") as f:
            cameras = f["K"].shape[0]
        _mark_lens(path, lens, cameras)
        entry["sha256"] = sha256_file(path)
    if lens.model != "pinhole":
        meta["schema_version"] = LENS_SCHEMA_VERSION
    (directory / "dataset.json").write_text(json.dumps(meta, indent=2))
    return directory


def _mark_noisy(path: Path, frames: int, cameras: int, noisy_cameras: int) -> None:
    """Add the datasets and attrs of a corrupted shard, first ``noisy_cameras`` flagged."""
    noisy = np.zeros((frames, cameras), bool)
    noisy[:, :noisy_cameras] = True
    with h5py.File(path, "r+") as f:
        f.create_dataset("noisy", data=noisy)
        f.create_dataset("corruption", data=noisy.astype(np.uint8))
        f.create_dataset("severity", data=noisy.astype(np.uint8) * 3)
        f.attrs["corruption_names"] = '["none", "gaussian_noise"]'
        f.attrs["noisy_cameras"] = noisy_cameras
        f.attrs["corruption_mode"] = "first-n"
        f.attrs["source"] = json.dumps({"file": path.name})  # every corrupted shard names it


@pytest.fixture(scope="session", autouse=True)
def harbour_cache(tmp_path_factory):
    """One compiled-harbour cache (simgen.render.model_cache) for the whole run, shared by the
    xdist workers and the programs the tests start: each harbour is built once, and the
    user's own cache is left alone. A ``$SIMGEN_CACHE`` of the caller's is kept."""
    if "SIMGEN_CACHE" in os.environ:
        yield
        return
    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    os.environ["SIMGEN_CACHE"] = str(root / "simgen-cache")
    try:
        yield
    finally:
        del os.environ["SIMGEN_CACHE"]


@pytest.fixture
def synthetic_dataset(tmp_path: Path):
    """Factory: ``synthetic_dataset(name="clean", **kwargs) -> Path`` under ``tmp_path``."""

    def make(name: str = "clean", **kwargs) -> Path:
        return write_synthetic_dataset(tmp_path / name, **kwargs)

    return make


@pytest.fixture(scope="module")
def one_torch_thread():
    """One intra-op torch thread for a test module: on a small shared CPU, OpenMP's spinning
    threads slow tiny models down many times over."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def instance_render(tmp_path_factory) -> Path:
    """2 frames x 5 cameras of 48 x 64 in one shard, rendered with ``--instances`` (the default
    renderer); shared by every test that only reads it."""
    from simgen.cli import main

    out = tmp_path_factory.mktemp("instance-render") / "circle"
    assert main(["render", "--formation", "circle", "--frames", "2", "--frames-per-shard", "2",
                 "--height", "48", "--width", "64", "--out", str(out), "--instances",
                 "--no-progress"]) == 0
    return out
