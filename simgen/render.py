"""Offscreen rendering of every drone camera into HDF5 shards (``simgen render``).

Reads top to bottom in four parts:

1. the OpenGL backend (chosen before MuJoCo is imported);
2. :class:`MultiCameraRenderer`: one GL context, two passes per camera: a lit RGB pass with
   shadows, then a flat segmentation pass whose depth buffer gives z-depth;
3. :class:`RenderPlan` and :func:`render_shard`: one shard of frames, deterministic in the
   run's seed and the shard's index;
4. :func:`render_dataset` and the command: worker processes (``spawn``), slices for batch
   schedulers, ``--resume``/``--force``, ``dataset.json`` last.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from simgen import __version__
from simgen.conventions import CLASS_NAMES, SKY, intrinsics, pose_from_mujoco
from simgen.errors import UsageError
from simgen.formations import (
    FormationConfig,
    add_formation_arguments,
    drone_mocap_poses,
    formation_config_from_args,
    trajectory,
)
from simgen.shards import (
    DATASET_JSON,
    PARTIAL_SUFFIX,
    SHARD_GLOB,
    ShardWriter,
    partial_path,
    read_attrs,
    sha256_file,
    shard_name,
    write_dataset_json,
)

#: Largest image side we accept. The offscreen framebuffer is sized to the image, and
#: llvmpipe's (and most GPUs') maximum renderbuffer size is 8192 or more.
MAX_IMAGE_SIDE = 8192


class RenderError(Exception):
    """Rendering failed for a reason that is not the user's input (GL, a dead worker)."""


# ---------------------------------------------------------------------------------------------
# 1. OpenGL backend


def _probe_backend(name: str) -> str | None:
    """None if an offscreen context of ``MUJOCO_GL=name`` can be created, else the error."""
    code = "import mujoco; c = mujoco.GLContext(8, 8); c.make_current(); c.free()"
    env = {**os.environ, "MUJOCO_GL": name, "PYOPENGL_PLATFORM": name}
    try:
        proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                              text=True, timeout=60)
    except subprocess.TimeoutExpired:
        return "timed out"
    if proc.returncode == 0:
        return None
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else f"exit status {proc.returncode}"


def select_gl_backend() -> str:
    """Choose MuJoCo's offscreen backend before ``mujoco`` is imported.

    ``MUJOCO_GL`` from the user wins. Otherwise EGL is tried, then OSMesa, each in a short
    subprocess (MuJoCo binds the backend at import, so a failed try cannot be undone in this
    process). The choice goes into the environment, so worker processes inherit it.

    Returns:
        The backend name.

    Raises:
        RenderError: naming both backends and their errors when neither works.
    """
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if "mujoco" in sys.modules:
        # Already imported by the caller: it bound whatever backend its environment named.
        return "default"
    errors = {}
    for name in ("egl", "osmesa"):
        error = _probe_backend(name)
        if error is None:
            os.environ["MUJOCO_GL"] = name
            os.environ["PYOPENGL_PLATFORM"] = name
            return name
        errors[name] = error
    raise RenderError(
        "no offscreen OpenGL backend works: MUJOCO_GL=egl failed ({egl}); MUJOCO_GL=osmesa "
        "failed ({osmesa}). Install EGL (Debian: libegl1) or OSMesa (libosmesa6), or set "
        "MUJOCO_GL yourself.".format(**errors)
    )


# ---------------------------------------------------------------------------------------------
# 2. Rendering all cameras of a model


class MultiCameraRenderer:
    """Renders RGB, z-depth and segmentation of every camera of a compiled model.

    One GL context and one ``MjrContext`` serve all cameras. Per camera, two passes:

    - RGB: lit, with shadows, skybox, haze;
    - segmentation: flat id colours (MuJoCo's ``mjRND_SEGMENT | mjRND_IDCOLOR``); its depth
      buffer gives z-depth, as ``mujoco.Renderer`` does for accuracy at far range.

    Use as a context manager; :meth:`close` is safe after a failed ``__init__``.

    Args:
        model: compiled ``mujoco.MjModel`` whose offscreen buffer is at least height x width.
        height, width: image size.
        geom_class: (ngeom,) uint8 class of every model geom.
    """

    def __init__(self, model, height: int, width: int, geom_class: np.ndarray) -> None:
        import mujoco

        self._gl = None
        self._con = None
        self.model, self.height, self.width = model, height, width
        if model.vis.global_.offwidth < width or model.vis.global_.offheight < height:
            raise ValueError(
                f"image {height}x{width} exceeds the offscreen buffer "
                f"{model.vis.global_.offheight}x{model.vis.global_.offwidth}: add "
                f'<visual><global offwidth="{width}" offheight="{height}"/></visual>'
            )
        self.geom_class = np.asarray(geom_class, dtype=np.uint8)
        self._gl = mujoco.GLContext(width, height)
        self._gl.make_current()
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        # Reversed depth map (1 at near, 0 at far) keeps float precision at long range.
        self._con.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom))
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, width, height)
        flags = self._scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = True
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = True
        flags[mujoco.mjtRndFlag.mjRND_HAZE] = True
        flags[mujoco.mjtRndFlag.mjRND_FOG] = True
        # Planar reflections redraw the scene once more per reflective geom.
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self._rgb = np.empty((height, width, 3), np.uint8)
        self._ids = np.empty((height, width, 3), np.uint8)
        self._zbuf = np.empty((height, width), np.float32)
        # Reversed depth map: window depth d in [0, 1], 1 at near, 0 at far.
        # z = near * far / (near + d * (far - near)) undoes the projection.
        extent = model.stat.extent
        self.near = float(model.vis.map.znear * extent)
        self.far = float(model.vis.map.zfar * extent)
        # A class lookup per scene geom index, rebuilt per pass (index 0 = background = sky).
        self._lut = np.zeros(self._scene.maxgeom + 1, np.uint8)
        self._mujoco = mujoco

    @property
    def num_cameras(self) -> int:
        return self.model.ncam

    def _update(self, data, camera: int) -> None:
        self._camera.fixedcamid = camera
        self._mujoco.mjv_updateScene(self.model, data, self._option, self._perturb, self._camera,
                                     self._mujoco.mjtCatBit.mjCAT_ALL, self._scene)

    def _segment_flags(self, on: bool) -> None:
        self._scene.flags[self._mujoco.mjtRndFlag.mjRND_SEGMENT] = on
        self._scene.flags[self._mujoco.mjtRndFlag.mjRND_IDCOLOR] = on

    def render_camera(
        self, data, camera: int, rgb: np.ndarray, depth: np.ndarray, seg: np.ndarray
    ) -> None:
        """Render one camera into ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres
        (0 = no geometry) and ``seg`` (H, W) uint8 class, in place."""
        mj = self._mujoco
        self._update(data, camera)
        # Pass 1: lit RGB with shadows.
        self._segment_flags(False)
        mj.mjr_render(self._rect, self._scene, self._con)
        mj.mjr_readPixels(self._rgb, None, self._rect, self._con)
        rgb[:] = self._rgb[::-1]  # GL rows run bottom to top
        # Pass 2: segmentation ids and the depth buffer of the same geometry.
        self._segment_flags(True)
        mj.mjr_render(self._rect, self._scene, self._con)
        mj.mjr_readPixels(self._ids, self._zbuf, self._rect, self._con)
        # Segment id colour = scene geom index + 1 packed as r + 256 g + 65536 b; 0 = nothing.
        ids = self._ids[::-1].astype(np.int32)
        ids = ids[..., 0] | (ids[..., 1] << 8) | (ids[..., 2] << 16)
        n = self._scene.ngeom
        lut = self._lut
        lut[:] = SKY
        geoms = self._scene.geoms
        geom_type = mj.mjtObj.mjOBJ_GEOM
        for k in range(n):
            g = geoms[k]
            if g.objtype == geom_type:
                lut[k + 1] = self.geom_class[g.objid]
        seg[:] = lut[np.where(ids <= n, ids, 0)]
        d = self._zbuf[::-1].astype(np.float64)
        z = self.near * self.far / (self.near + d * (self.far - self.near))
        z[(ids == 0) | (d <= 0.0)] = 0.0  # sky and beyond the far plane: invalid
        depth[:] = z

    def render(self, data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All cameras: rgb (N, H, W, 3) uint8, depth (N, H, W) float32, seg (N, H, W) uint8."""
        n, h, w = self.num_cameras, self.height, self.width
        rgb = np.empty((n, h, w, 3), np.uint8)
        depth = np.empty((n, h, w), np.float32)
        seg = np.empty((n, h, w), np.uint8)
        for i in range(n):
            self.render_camera(data, i, rgb[i], depth[i], seg[i])
        return rgb, depth, seg

    def close(self) -> None:
        """Free the GL resources (safe to call twice or after a failed ``__init__``)."""
        if self._con is not None:
            self._con.free()
            self._con = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> MultiCameraRenderer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------
# 3. One shard


@dataclass(frozen=True)
class RenderPlan:
    """Everything that decides a dataset's bytes, plus where it goes.

    Args:
        formation: drones, cameras, trajectory.
        frames_per_shard: frames per shard file (the last shard may hold fewer).
        out: dataset directory.
        scene_params: keyword arguments of :class:`simgen.scene.SceneConfig` besides the seed.
    """

    formation: FormationConfig
    frames_per_shard: int = 50
    out: Path = Path("data/circle")
    scene_params: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        f = self.formation
        if not isinstance(self.frames_per_shard, int) or self.frames_per_shard <= 0:
            raise UsageError(
                f"--frames-per-shard must be a positive integer, got {self.frames_per_shard!r}"
            )
        for name, value in (("height", f.height), ("width", f.width)):
            if value > MAX_IMAGE_SIDE:
                raise UsageError(
                    f"--{name} {value} exceeds the offscreen buffer limit of {MAX_IMAGE_SIDE} px"
                )
        object.__setattr__(self, "out", Path(self.out))

    @property
    def num_shards(self) -> int:
        return -(-self.formation.frames // self.frames_per_shard)

    def shard_frames(self, index: int) -> range:
        """Global frame indices of shard ``index``."""
        start = index * self.frames_per_shard
        return range(start, min(start + self.frames_per_shard, self.formation.frames))

    def scene_config(self):
        from simgen.scene import SceneConfig

        return SceneConfig(seed=self.formation.seed, **self.scene_params)

    def settings_json(self) -> dict:
        """What a shard's bytes depend on (compared on ``--resume``)."""
        return {"formation": self.formation.to_json(), "frames_per_shard": self.frames_per_shard,
                "scene": self.scene_config().to_json()}


def build_model(plan: RenderPlan):
    """Compile the harbour with the formation's drones.

    Returns:
        (model, geom_class (ngeom,) uint8).
    """
    from simgen import scene

    spec = scene.build_spec(plan.scene_config())
    from simgen.formations import add_drones

    add_drones(spec, plan.formation)
    spec.visual.global_.offwidth = max(plan.formation.width, spec.visual.global_.offwidth)
    spec.visual.global_.offheight = max(plan.formation.height, spec.visual.global_.offheight)
    model = spec.compile()
    return model, scene.geom_classes(model)


class FrameSource:
    """A compiled model, its renderer and the trajectory: renders frames by global index."""

    def __init__(self, plan: RenderPlan) -> None:
        import mujoco

        from simgen.scene import flight_area

        self.plan = plan
        self._scene_config = plan.scene_config()
        self.model, self.geom_class = build_model(plan)
        self.data = mujoco.MjData(self.model)
        self.poses, self.times = trajectory(plan.formation, flight_area(self._scene_config))
        f = plan.formation
        self.renderer = MultiCameraRenderer(self.model, f.height, f.width, self.geom_class)
        n = f.cameras
        self._drone_mocap = [self.model.body(f"drone_{i}").mocapid[0] for i in range(n)]
        self._camera_mocap = [self.model.body(f"camera_{i}").mocapid[0] for i in range(n)]
        self._cam_ids = [self.model.camera(f"camera_{i}").id for i in range(n)]
        if self._cam_ids != list(range(n)) or self.model.ncam != n:
            raise RenderError("the scene must not define cameras of its own")
        self._sun_mocap = None
        try:
            self._sun_mocap = self.model.body("sun").mocapid[0]
        except KeyError:
            pass
        self.K = np.repeat(intrinsics(f.fovy_deg, f.height, f.width)[None], n, axis=0)

    def set_frame(self, frame: int) -> np.ndarray:
        """Move drones, cameras and sun to ``frame``; return the cameras' (N, 4, 4) poses as
        MuJoCo computed them (camera-to-world, OpenCV axes)."""
        import mujoco

        from simgen.scene import sun_position

        body_pos, body_quat, cam_pos, cam_quat = drone_mocap_poses(self.poses[frame])
        d = self.data
        d.mocap_pos[self._drone_mocap] = body_pos
        d.mocap_quat[self._drone_mocap] = body_quat
        d.mocap_pos[self._camera_mocap] = cam_pos
        d.mocap_quat[self._camera_mocap] = cam_quat
        if self._sun_mocap is not None and self._sun_mocap >= 0:
            # MuJoCo centres the sun's shadow box on the light: keep it on the formation.
            centre = np.append(cam_pos[:, :2].mean(axis=0), 0.0)
            d.mocap_pos[self._sun_mocap] = sun_position(self._scene_config, centre)
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_camlight(self.model, d)
        return np.stack([pose_from_mujoco(d.cam_xpos[i], d.cam_xmat[i])
                         for i in range(self.plan.formation.cameras)])

    def close(self) -> None:
        self.renderer.close()


def shard_attrs(plan: RenderPlan, index: int) -> dict:
    """Root attributes of shard ``index`` (DESIGN's list plus ``render``, the full settings)."""
    import mujoco

    f = plan.formation
    return {
        "formation": f.formation, "num_cameras": f.cameras, "height": f.height,
        "width": f.width, "fovy_deg": f.fovy_deg, "seed": f.seed, "shard_index": index,
        "class_names": list(CLASS_NAMES), "scene": plan.scene_config().to_json(),
        "simgen_version": __version__, "mujoco_version": mujoco.__version__,
        "render": plan.settings_json(),
    }


def render_shard(
    source: FrameSource, index: int, tick: Callable[[int], None] | None = None
) -> dict:
    """Render shard ``index`` of ``source.plan`` to its final path, atomically.

    Args:
        source: the model, renderer and trajectory.
        index: shard index.
        tick: called with 1 after each frame (progress).

    Returns:
        ``{"file", "frames", "sha256"}`` of the finished shard.
    """
    plan = source.plan
    frames = plan.shard_frames(index)
    path = plan.out / shard_name(index)
    f = plan.formation
    with ShardWriter(path, len(frames), source.K, f.height, f.width,
                     shard_attrs(plan, index)) as writer:
        for g in frames:
            pose = source.set_frame(g)
            rgb, depth, seg = source.renderer.render(source.data)
            writer.add_frame(rgb, depth, seg, pose, time=source.times[g], frame=g)
            if tick is not None:
                tick(1)
        sha = writer.finalize()
    return {"file": path.name, "frames": len(frames), "sha256": sha}


# Worker processes: one FrameSource (model + GL context) each, made once by the initializer.
_WORKER: dict = {}


def _init_worker(plan: RenderPlan, queue, one_thread: bool) -> None:
    if one_thread:
        os.environ.setdefault("LP_NUM_THREADS", "1")
    _WORKER["source"] = FrameSource(plan)
    _WORKER["queue"] = queue


def _worker_render(index: int) -> dict:
    queue = _WORKER["queue"]
    return render_shard(_WORKER["source"], index, tick=queue.put)


# ---------------------------------------------------------------------------------------------
# 4. A dataset


def _shard_is_complete(path: Path, plan: RenderPlan) -> bool:
    """True if ``path`` is a finished shard of exactly these settings."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            attrs = read_attrs(f)
            frames = f["frame"].shape[0]
    except (OSError, KeyError):
        return False
    if attrs.get("render") != json.loads(json.dumps(plan.settings_json())):
        raise UsageError(
            f"{path} was rendered with other settings; use --force to render {plan.out} anew "
            "or the original flags with --resume"
        )
    return frames == len(plan.shard_frames(int(path.stem.split("-")[1])))


def _check_writable(out: Path) -> None:
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"cannot write {out}: {parent} is not a writable directory")


def _remove_partials(out: Path, indices: Iterable[int]) -> None:
    for i in indices:
        partial_path(out / shard_name(i)).unlink(missing_ok=True)


def render_dataset(
    plan: RenderPlan,
    workers: int = 1,
    shard_index: int = 0,
    num_shards: int = 1,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
) -> dict | None:
    """Render the shards of ``plan`` (or the slice ``shard_index`` of ``num_shards``).

    Shard i belongs to slice ``i % num_shards``. ``dataset.json`` is written by whichever
    slice finds every shard complete when it finishes.

    Args:
        plan: what to render and where.
        workers: processes (each its own GL context); 1 renders in this process.
        shard_index, num_shards: the slice of shards for this process (batch schedulers).
        resume: keep complete shards of the same settings, redo the rest.
        force: delete this dataset's existing files first.
        progress: show a progress bar (on stderr).

    Returns:
        The ``dataset.json`` contents once the dataset is complete, else None.

    Raises:
        UsageError: bad arguments or an existing output without ``--force``/``--resume``.
        RenderError: a worker died or the GL backend failed; no partial shard is left.
    """
    from tqdm import tqdm

    if not isinstance(workers, int) or workers < 1:
        raise UsageError(f"--workers must be a positive integer, got {workers!r}")
    if num_shards < 1 or not 0 <= shard_index < num_shards:
        raise UsageError(
            f"--shard-index {shard_index} must lie in 0..{num_shards - 1} (--num-shards "
            f"{num_shards})"
        )
    if resume and force:
        raise UsageError("--resume and --force contradict each other; pick one")
    out = plan.out
    mine = [i for i in range(plan.num_shards) if i % num_shards == shard_index]
    _check_writable(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory")
    existing = [out / shard_name(i) for i in mine if (out / shard_name(i)).exists()]
    has_json = (out / DATASET_JSON).exists()
    if force and out.is_dir():
        if num_shards > 1:  # a slice clears only its own shards: others may be writing theirs
            victims = [p for i in mine for p in (out / shard_name(i),
                                                 partial_path(out / shard_name(i)))]
        else:
            victims = [*out.glob(SHARD_GLOB), *out.glob(".shard-*" + PARTIAL_SUFFIX)]
        for p in victims:
            p.unlink(missing_ok=True)
        (out / DATASET_JSON).unlink(missing_ok=True)
    elif not resume and (has_json or existing):
        what = "a dataset" if has_json else f"{len(existing)} shard(s) of an interrupted render"
        raise UsageError(
            f"{out} already holds {what}; add --force to overwrite it or --resume to finish it"
        )

    todo = [i for i in mine if not (resume and _shard_is_complete(out / shard_name(i), plan))]
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    _remove_partials(out, todo)
    total = sum(len(plan.shard_frames(i)) for i in todo)
    bar = tqdm(total=total, unit="frame", desc=f"render {out}", disable=not progress,
               dynamic_ncols=True)
    hashes: dict[int, str] = {}  # shard index -> sha256 computed when it was finalized
    try:
        if workers == 1 or len(todo) <= 1:
            source = FrameSource(plan) if todo else None
            try:
                for i in todo:
                    hashes[i] = render_shard(source, i, tick=bar.update)["sha256"]
            finally:
                if source is not None:
                    source.close()
        else:
            hashes = _render_in_workers(plan, todo, min(workers, len(todo)), bar)
    except BaseException:
        _remove_partials(out, todo)
        if created and not any(out.iterdir()):
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        bar.close()
    return _finish_dataset(plan, hashes)


def _render_in_workers(plan: RenderPlan, todo: list[int], workers: int, bar) -> dict[int, str]:
    """Render shards ``todo`` in ``workers`` spawned processes; return their sha256 by index."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")  # forking after a GL context exists hangs
    queue = ctx.Queue()
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(plan, queue, True)) as pool:
        futures = {pool.submit(_worker_render, i): i for i in todo}
        pending = set(futures)
        hashes: dict[int, str] = {}
        try:
            while pending:
                while not queue.empty():
                    bar.update(queue.get())
                done = {f for f in pending if f.done()}
                for f in done:
                    hashes[futures[f]] = f.result()["sha256"]  # re-raises a worker's error
                pending -= done
                time.sleep(0.05)
            while not queue.empty():
                bar.update(queue.get())
        except BrokenProcessPool:
            raise RenderError(
                "a render worker died (killed, or out of memory); the shards it was writing "
                f"were removed; rerun with --resume to finish {plan.out}"
            ) from None
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    return hashes


def _finish_dataset(plan: RenderPlan, hashes: dict[int, str]) -> dict | None:
    """Write ``dataset.json`` if every shard is complete; return it (None if not yet).

    ``hashes`` holds the sha256 of the shards this process just wrote; only the others (kept
    by ``--resume``, or written by other slices) are read again to hash them.
    """
    shards = []
    for i in range(plan.num_shards):
        path = plan.out / shard_name(i)
        if not path.exists():
            return None
        shards.append({"file": path.name, "frames": len(plan.shard_frames(i)),
                       "sha256": hashes.get(i) or sha256_file(path)})
    f = plan.formation
    meta = {
        "formation": f.formation, "seed": f.seed, "num_cameras": f.cameras,
        "height": f.height, "width": f.width, "fovy_deg": f.fovy_deg,
        "class_names": list(CLASS_NAMES), "frames_per_shard": plan.frames_per_shard,
        "render": plan.settings_json(),
    }
    return write_dataset_json(plan.out, meta, shards)


# ---------------------------------------------------------------------------------------------
# Command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from simgen.scene import add_layout_arguments

    add_formation_arguments(parser)
    add_layout_arguments(parser.add_argument_group("harbour layout (seeded by --seed)"))
    g = parser.add_argument_group("output and scale")
    g.add_argument("--frames-per-shard", type=int, default=50, help="frames per shard file")
    g.add_argument("--out", type=Path, default=None, help="dataset directory (default: "
                   "data/<formation>)")
    g.add_argument("--workers", type=int, default=1,
                   help="render processes, each with its own GL context")
    g.add_argument("--shard-index", type=int, default=0,
                   help="render only shards i with i %% num-shards == shard-index")
    g.add_argument("--num-shards", type=int, default=1,
                   help="number of slices the shards are split into (batch schedulers)")
    g.add_argument("--resume", action="store_true",
                   help="keep complete shards of the same settings, redo the rest")
    g.add_argument("--force", action="store_true", help="overwrite an existing dataset")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    formation = formation_config_from_args(args)
    out = args.out if args.out is not None else Path("data") / formation.formation
    from simgen.scene import SceneConfig, layout_from_args

    scene_params = layout_from_args(args)
    SceneConfig(seed=formation.seed, **scene_params)  # validate before anything is written
    plan = RenderPlan(formation=formation, frames_per_shard=args.frames_per_shard, out=out,
                      scene_params=scene_params)
    try:
        select_gl_backend()  # a no-op after the CLI's choice; kept for callers of main()
        t0 = time.perf_counter()
        meta = render_dataset(plan, workers=args.workers, shard_index=args.shard_index,
                              num_shards=args.num_shards, resume=args.resume, force=args.force,
                              progress=not args.no_progress)
    except RenderError as e:
        print(f"simgen render: error: {e}", file=sys.stderr)
        return 1
    seconds = time.perf_counter() - t0
    if meta is None:
        print(f"rendered slice {args.shard_index} of {args.num_shards} into {out} in "
              f"{seconds:.1f} s; dataset.json follows when every slice is done")
    else:
        print(f"wrote {out}: {meta['frames']} frames x {formation.cameras} cameras in "
              f"{len(meta['shards'])} shard(s), {seconds:.1f} s")
    return 0
