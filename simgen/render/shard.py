"""One shard: the plan of a dataset, the compiled model and trajectory, and its frames."""

from __future__ import annotations

import functools
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from simgen import __version__
from simgen.core.conventions import CAMERAS, CLASS_NAMES, camera_fovy, intrinsics, pose_from_mujoco
from simgen.core.errors import UsageError
from simgen.core.flags import check_bounds, command_flags, setting, settings_field
from simgen.core.lens import DRONE_LENS, LENSES, Lens
from simgen.core.limits import MAX_FRAMES, MAX_SHARDS
from simgen.core.schema import REMAKE_OUT
from simgen.core.shards import ShardWriter, shard_name
from simgen.formations import (
    FormationConfig,
    drone_bodies,
    drone_mocap_poses,
    trajectory,
)
from simgen.harbour.config import SceneConfig
from simgen.harbour.look import LOOK_GROUP, LOOK_REVISION, LookConfig, randomized
from simgen.harbour.objects import THING_CLASSES
from simgen.render.backend import (
    RENDERERS,
    RenderError,
    release_freed_memory,
    render_driver,
    share_one_heap,
)
from simgen.render.classic import MultiCameraRenderer
from simgen.render.sensor import SensorConfig, SensorStage, sensor_flags

if TYPE_CHECKING:
    from simgen.render.filament import ThreadedRenderer

#: Stream of the per-shard randomisation, apart from every other use of the seed.
RANDOMIZE_STREAM = 0x5EED
#: The argparse group of ``simgen render``'s output flags.
OUTPUT_GROUP = "output and scale"


@dataclass(frozen=True)
class RenderPlan:
    """Everything that decides a dataset's bytes, plus where it goes.

    Args:
        formation: drones, cameras, trajectory.
        frames_per_shard: frames per shard file (the last shard may hold fewer).
        out: dataset directory.
        scene_params: keyword arguments of :class:`simgen.harbour.SceneConfig` besides the seed.
        renderer: ``filament`` (physically based, Vulkan) or ``classic`` (MuJoCo's OpenGL).
        look: weather, haze, exposure, ... of the Filament look (None: a clear day).
        randomize: draw each shard's sun and look from the seed and the shard index
            (:func:`simgen.harbour.look.randomized`), for domain randomisation.
        instances: also label every object: instance maps, the object table with 3-D boxes
            and the 2-D boxes (:mod:`simgen.render.instances`; schema version 2).
        camera: camera model (:data:`simgen.core.conventions.CAMERAS`): ``paper`` keeps the
            formation's fovy; ``drone`` sets it from an 84 deg diagonal field of view (K
            and the shard's ``fovy_deg`` follow).
        sensor: the camera's sensor stage on every RGB image (:mod:`simgen.render.sensor`;
            None: the defaults, on for Filament and off for classic).
        lens: the lens model (:data:`simgen.core.lens.LENSES`); None: the camera's
            (``paper``: the pinhole; ``drone``: :data:`simgen.core.lens.DRONE_LENS`). Set to
            the model used once the plan is made.
        distortion: its coefficients in OpenCV's order (``k1 k2 p1 p2 [k3]`` or ``k1..k4``);
            with ``lens`` None, the camera's.
    """

    formation: FormationConfig
    frames_per_shard: int = setting(50, "frames per shard file", group=OUTPUT_GROUP, low=1,
                                    high=MAX_FRAMES)
    out: Path = Path("data/circle")  # --out's own default is data/<formation>
    scene_params: dict = field(default_factory=dict)
    #: Its flag is the shared ``--renderer``, whose default (None) picks Filament where it starts.
    renderer: str = setting("filament", choices=RENDERERS)
    look: LookConfig | None = None
    randomize: bool = setting(False, "domain randomisation: each shard draws its sun, weather, "
                              "haze, exposure and container palette from --seed and its index",
                              group=LOOK_GROUP)
    instances: bool = setting(False, "also label every container, vehicle, ship, crane, "
                              "building and drone: instance maps, 3-D boxes and 2-D boxes "
                              "(docs/schema.md; export them with simgen export coco)",
                              group="annotations")
    camera: str = setting("paper", "paper: the formation's --fovy (90, as the paper); drone: a "
                          "mapping drone's 84 deg diagonal field of view (fovy 56.7 at 4:3), in "
                          "K and the shard (default: paper)", group="camera", choices=CAMERAS)
    sensor: SensorConfig | None = None
    lens: str | None = setting(None, "the lens: pinhole, brown-conrady (--distortion k1 k2 p1 "
                               "p2 [k3]) or fisheye (k1 k2 k3 k4), OpenCV's models; every "
                               "channel and label is drawn through it (default: the camera's: "
                               "pinhole for paper, a survey drone's mild barrel for drone; "
                               "docs/lens.md)", group="camera", choices=LENSES)
    distortion: tuple[float, ...] = setting((), "the lens's coefficients in OpenCV's order, "
                                            "as cv2.projectPoints takes them (default: the "
                                            "camera's)", group="camera", metavar="K")

    def __post_init__(self) -> None:
        import dataclasses

        f = self.formation
        if self.camera not in CAMERAS:
            raise UsageError(f"--camera {self.camera!r} is not one of: {', '.join(CAMERAS)}")
        if self.camera != "paper":
            fovy = camera_fovy(self.camera, f.height, f.width)
            if f.fovy_deg != 90.0 and abs(f.fovy_deg - fovy) > 1e-9:
                raise UsageError(f"--camera {self.camera} sets the field of view ({fovy:.2f} "
                                 f"deg at {f.height}x{f.width}); drop --fovy {f.fovy_deg:g}")
            object.__setattr__(self, "formation", dataclasses.replace(f, fovy_deg=fovy))
            f = self.formation
        self._resolve_lens()
        check_bounds(self)
        fps = self.frames_per_shard
        if self.num_shards > MAX_SHARDS:
            raise UsageError(
                f"--frames {self.formation.frames} in shards of --frames-per-shard {fps} makes "
                f"{self.num_shards} shards, more than {MAX_SHARDS}: raise --frames-per-shard")
        if self.renderer not in RENDERERS:
            raise UsageError(f"--renderer {self.renderer!r} is not one of: {', '.join(RENDERERS)}")
        if self.renderer == "classic" and (self.look is not None or self.randomize):
            raise UsageError("--weather, --exposure, --haze and --randomize set the Filament "
                             "look; they need --renderer filament")
        object.__setattr__(self, "out", Path(self.out))
        if self.sensor is None:
            object.__setattr__(self, "sensor", SensorConfig())

    def _resolve_lens(self) -> None:
        """Set ``lens`` and ``distortion`` to the lens used (the camera's where None) and
        refuse, in one line, one the renderer cannot draw (:meth:`Lens.check`)."""
        f = self.formation
        model, coeffs = self.lens, tuple(self.distortion or ())
        if model is None:
            if coeffs:
                raise UsageError(f"--distortion {' '.join(f'{c:g}' for c in coeffs)}: give "
                                 "the lens it belongs to, --lens brown-conrady or fisheye")
            model, coeffs = DRONE_LENS if self.camera == "drone" else ("pinhole", ())
        lens = Lens(model, coeffs)
        lens.check(intrinsics(f.fovy_deg, f.height, f.width), f.height, f.width)
        object.__setattr__(self, "lens", lens.model)
        object.__setattr__(self, "distortion", lens.distortion)

    def camera_lens(self) -> Lens:
        """The lens every frame is drawn through."""
        return Lens(self.lens, self.distortion)

    def source_formation(self) -> FormationConfig:
        """The formation whose cameras the renderer draws: this plan's, or under a lens that
        is not the pinhole the wider pinhole of :meth:`Lens.source` (its fovy and size) that
        the lens's image is resampled from (:mod:`simgen.render.distort`)."""
        import dataclasses

        f, lens = self.formation, self.camera_lens()
        if lens.is_pinhole:
            return f
        fovy, h, w = lens.source(intrinsics(f.fovy_deg, f.height, f.width), f.height, f.width)
        return dataclasses.replace(f, fovy_deg=fovy, height=h, width=w)

    @property
    def num_shards(self) -> int:
        return -(-self.formation.frames // self.frames_per_shard)

    def shard_frames(self, index: int) -> range:
        """Global frame indices of shard ``index``."""
        start = index * self.frames_per_shard
        return range(start, min(start + self.frames_per_shard, self.formation.frames))

    def sensor_stage(self) -> SensorStage | None:
        """The sensor stage of this plan's RGB images, None where it is off."""
        if not self.sensor.enabled(self.renderer):
            return None
        return SensorStage(self.sensor, self.formation.seed)

    def scene_config(self) -> SceneConfig:
        """The harbour of the whole dataset (its layout; the sun of an unrandomised one)."""
        return SceneConfig(seed=self.formation.seed, **self.scene_params)

    def shard_look(self, index: int) -> tuple[SceneConfig, LookConfig | None]:
        """The scene (with its sun) and look of shard ``index``; None look: classic."""
        scene = self.scene_config()
        if self.renderer == "classic":
            return scene, None
        look = self.look or LookConfig()
        if self.randomize:
            rng = np.random.default_rng([self.formation.seed, index, RANDOMIZE_STREAM])
            scene, look = randomized(scene, look, rng)
        return scene, look

    def to_json(self) -> dict:
        """What a shard's bytes depend on (attr ``render``; compared on ``--resume``)."""
        look = None if self.renderer == "classic" else (self.look or LookConfig()).to_json()
        out = {"formation": self.formation.to_json(), "frames_per_shard": self.frames_per_shard,
               "scene": self.scene_config().to_json(), "renderer": self.renderer,
               "look": look, "randomize": self.randomize}
        if self.instances:  # absent otherwise, so datasets made before the flag still resume
            out["instances"] = True
        if self.camera != "paper":  # likewise
            out["camera"] = self.camera
        # absent in Filament shards before simgen 0.2.0 and in classic ones before look
        # revision 6 (the land's seams), whose bytes differ: --resume does not mix them
        out["look_revision"] = LOOK_REVISION
        if self.sensor.enabled(self.renderer):  # absent where off: the renderer's own pixels
            out["sensor"] = self.sensor.to_json()
        if self.lens != "pinhole" or self.camera != "paper":  # absent for the paper's pinhole
            out["lens"] = self.camera_lens().to_json()
        return out


def build_model(plan: RenderPlan, index: int = 0):
    """Compile the harbour of shard ``index`` (its sun and look) with the formation's drones.

    The last few models are kept per process (building the physically based harbour takes
    seconds: textures, normal and roughness maps, the sky), keyed by the frozen settings they
    depend on: the scene, the look, and of the formation only what the model holds (the
    drones and their cameras' fovy, the image size), so the flights of one harbour (other
    paths, formations, frame counts) share one build; the renderers only read them. A
    harbour built once is kept on disk too (:mod:`simgen.render.model_cache`), so the next
    process reads it instead of building it. With ``randomize`` every shard has a sun and
    look of its own: read from the disk when there and not written (it would only push the
    reusable harbours out), and built from the same unlit harbour (layout, meshes, textures,
    material maps), kept in the process, so a shard builds only its sky and lights.

    Returns:
        (model, geom_class (ngeom,) uint8).
    """
    scene, look = plan.shard_look(index)
    return _compiled(scene, look, drones_of(plan.source_formation()), per_shard=plan.randomize)


def drones_of(f: FormationConfig) -> FormationConfig:
    """What of a formation the model holds (drones, fovy, image size); the rest is the path,
    which the model lacks."""
    return FormationConfig(cameras=f.cameras, fovy_deg=f.fovy_deg, height=f.height,
                           width=f.width)


@functools.lru_cache(maxsize=2)
def _compiled(scene: SceneConfig, look: LookConfig | None, formation: FormationConfig,
              per_shard: bool = False):
    """The compiled model, from the on-disk cache (:mod:`simgen.render.model_cache`) when
    another process built it before. ``per_shard`` (``--randomize``): a model of one shard's
    sun and look, not written to that cache; built from the unlit harbour the last shard
    left (:func:`simgen.harbour.build.build_spec`'s ``reuse``)."""
    from simgen.formations import add_drones
    from simgen.harbour.build import build_spec, geom_classes
    from simgen.render import model_cache

    key = model_key(scene, look, formation)
    model = model_cache.load(key)
    if model is None:
        spec = build_spec(scene, look, reuse=per_shard)
        add_drones(spec, formation)
        spec.visual.global_.offwidth = max(formation.width, spec.visual.global_.offwidth)
        spec.visual.global_.offheight = max(formation.height, spec.visual.global_.offheight)
        model = spec.compile()
        if not per_shard:
            model_cache.store(key, model)
    return model, geom_classes(model)


def model_key(scene: SceneConfig, look: LookConfig | None, formation: FormationConfig) -> str:
    """The model cache's key of a harbour, its look and the drones of ``formation``."""
    from simgen.render import model_cache

    return model_cache.model_key(scene.to_json(), None if look is None else look.to_json(),
                                 formation.to_json())


class FrameSource:
    """A compiled model, its renderer and the trajectory: renders frames by global index.

    :meth:`start_shard` readies the model and renderer of a shard: the classic renderer is
    made once per process; Filament gets a fresh renderer per shard (its RGB noise sequence
    restarts with each, so a shard's bytes depend on the shard alone), and with
    ``randomize`` the model is rebuilt with the shard's own sun and look. What a model build
    or a closed renderer freed is handed back to the system, so memory stays flat over the
    shards, bar what Filament's lit views leave (:func:`simgen.render.filament.frames_per_process`).

    Told the shard that comes next (``start_shard(i, then=j)``), a Filament source of short
    shards (:func:`prefetches`) opens shard ``j``'s renderer in a thread of its own and draws
    its first frame there while shard ``i``'s frames are drawn: a fresh renderer's first frame
    is its slow one (the context's texture uploads, mostly one thread's page faults), and one
    process leaves the second core half idle meanwhile. The first frame is still the new
    renderer's first render, so the bytes are the same (a shard's frames are drawn in order:
    its renderer's render k is its frame k); the cost is a second context in memory while a
    shard is drawn. Such a source makes its process allocate from one heap
    (:func:`simgen.render.backend.share_one_heap`).
    """

    def __init__(self, plan: RenderPlan) -> None:
        from simgen.harbour import flight_area

        self.plan = plan
        f = plan.formation
        self.poses, self.times = trajectory(f, flight_area(plan.scene_config()))
        self.K = np.repeat(intrinsics(f.fovy_deg, f.height, f.width)[None], f.cameras, axis=0)
        # Under a lens the renderer draws the wider source pinhole, resampled by one map.
        self.lens = plan.camera_lens()
        src = plan.source_formation()
        self.render_size = (src.height, src.width)
        self.lens_map = None
        if not self.lens.is_pinhole:
            from simgen.render.distort import LensMap

            self.lens_map = LensMap(self.lens, self.K[0], f.height, f.width,
                                    (src.fovy_deg, src.height, src.width))
        self.model = self.renderer = None
        self.shard: int | None = None
        if prefetches(plan):  # two renderers at once: one heap, or their frees stay apart
            share_one_heap()
        self._next: _Prefetch | None = None  # the next shard's renderer, opened ahead
        self._first: tuple[int, Future] | None = None  # this shard's first frame, drawn ahead
        self.sensor = plan.sensor_stage()
        self.labeler = None
        if plan.instances:
            from simgen.render.instances import InstanceLabeler

            # The layout (so the objects) is the same for every shard; only the sun moves.
            self.labeler = InstanceLabeler(plan.scene_config(), f.cameras)
        self.start_shard(0)

    def start_shard(self, index: int, then: int | None = None) -> None:
        """Make the model and renderer that render shard ``index``; with ``then`` (the shard
        rendered after it) and :func:`prefetches`, open that shard's renderer meanwhile."""
        import mujoco

        plan = self.plan
        if self.shard != index:
            fresh_model = self.model is None or plan.randomize
            if fresh_model or plan.renderer == "filament":
                self._close_renderer()
            if fresh_model:
                self._scene_config, _ = plan.shard_look(index)
                self.model, self.geom_class = build_model(plan, index)
                self.data = mujoco.MjData(self.model)
                self._bind_bodies()
                release_freed_memory()  # the build's temporaries: textures, spec, meshes
            if self._next is not None and self._next.shard == index:
                self.renderer, self._first = self._next.renderer, self._next.first
                self._next = None
            if self.renderer is None:
                if plan.renderer == "filament":
                    from simgen.render.filament import FilamentRenderer

                    self.renderer = FilamentRenderer(self.model, *self.render_size,
                                                     self.geom_class)
                else:
                    self.renderer = MultiCameraRenderer(self.model, *self.render_size,
                                                        self.geom_class)
            self.shard = index
        ahead = then if then is not None and then != index and prefetches(plan) else None
        if self._next is not None and self._next.shard != ahead:
            self._close_next()
        if ahead is not None and self._next is None:
            self._next = _Prefetch.open(self, ahead)

    def _bind_bodies(self) -> None:
        n = self.plan.formation.cameras
        self._drone_mocap = [self.model.body(f"drone_{i}").mocapid[0] for i in range(n)]
        self._camera_mocap = [self.model.body(f"camera_{i}").mocapid[0] for i in range(n)]
        cam_ids = [self.model.camera(f"camera_{i}").id for i in range(n)]
        if cam_ids != list(range(n)) or self.model.ncam != n:
            raise RenderError("the scene must not define cameras of its own")
        self._sun_mocap = None
        try:
            self._sun_mocap = self.model.body("sun").mocapid[0]
        except KeyError:
            pass

    def set_frame(self, frame: int, data=None) -> np.ndarray:
        """Move drones, cameras and sun to ``frame`` (in ``data``, by default the source's
        own); return the cameras' (N, 4, 4) poses as MuJoCo computed them (camera-to-world,
        OpenCV axes)."""
        import mujoco

        from simgen.harbour import sun_position

        body_pos, body_quat, cam_pos, cam_quat = drone_mocap_poses(self.poses[frame])
        d = self.data if data is None else data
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

    def render(self, frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Move to ``frame`` and draw it: (poses (N, 4, 4), rgb, depth, seg), as
        :meth:`set_frame` and the renderer's ``render``, resampled through the plan's lens
        where it is not the pinhole (:mod:`simgen.render.distort`: optics come first), then
        the RGB through the plan's sensor stage (:mod:`simgen.render.sensor`; depth and seg
        as drawn). A shard's first frame drawn ahead (``start_shard``'s ``then``) is taken
        as it is."""
        pose = self.set_frame(frame)
        first, self._first = self._first, None
        if first is not None and first[0] == frame:
            rgb, depth, seg = first[1].result()
        else:
            rgb, depth, seg = self.renderer.render(self.data)
        if self.lens_map is not None:
            rgb, depth, seg = self.lens_map(rgb, depth, seg)
        if self.sensor is not None:
            rgb = self.sensor(rgb, frame)
        return pose, rgb, depth, seg

    def close(self) -> None:
        """Free the renderers, the one opened ahead too (safe to call twice)."""
        self._close_next()
        self._close_renderer()

    def _close_renderer(self) -> None:
        self._first = None
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None
            self.shard = None

    def _close_next(self) -> None:
        if self._next is not None:
            self._next.renderer.close()
            self._next = None


#: Longest shards whose next renderer is opened ahead (:func:`prefetches`).
PREFETCH_FRAMES = 16


def prefetches(plan: RenderPlan) -> bool:
    """Whether a source of ``plan`` opens the next shard's Filament renderer ahead: shards of
    at most :data:`PREFETCH_FRAMES` frames (a fresh renderer costs about two frames' time:
    over a tenth of such a shard, 2.5 % of the default 50), one model for all shards (not
    ``randomize``, whose next model is not built yet)."""
    return (plan.renderer == "filament" and not plan.randomize
            and plan.frames_per_shard <= PREFETCH_FRAMES)


@dataclass
class _Prefetch:
    """The renderer of shard ``shard``, opened in its own thread, and its first frame (the
    frame's index and the future of its render)."""

    shard: int
    renderer: ThreadedRenderer
    first: tuple[int, Future]

    @classmethod
    def open(cls, source: FrameSource, shard: int) -> _Prefetch:
        import mujoco

        from simgen.render.filament import ThreadedRenderer

        frame = source.plan.shard_frames(shard)[0]
        data = mujoco.MjData(source.model)  # its own: the source's moves on meanwhile
        source.set_frame(frame, data)
        renderer = ThreadedRenderer(source.model, *source.render_size, source.geom_class)
        return cls(shard, renderer, (frame, renderer.submit(data)))


def renderer_version(renderer: str) -> str:
    """``mujoco 4.0.1`` or ``mujoco-studio 4.0.1 (filament)``: what drew the pixels."""
    import mujoco

    if renderer == "classic":
        return f"mujoco {mujoco.__version__} (classic OpenGL)"
    try:
        from importlib.metadata import version

        return f"mujoco-studio {version('mujoco-studio')} (filament, vulkan)"
    except Exception:  # metadata missing in an unusual install: the mujoco version still says
        return f"mujoco {mujoco.__version__} (filament, vulkan)"


def shard_attrs(plan: RenderPlan, index: int) -> dict:
    """Root attributes of shard ``index``: docs/schema.md's list plus ``render`` (all settings),
    the renderer, its version and the shard's own scene and look."""
    import mujoco

    f = plan.formation
    scene, look = plan.shard_look(index)
    return {
        "formation": f.formation, "num_cameras": f.cameras, "height": f.height,
        "width": f.width, "fovy_deg": f.fovy_deg, "camera": plan.camera, "seed": f.seed,
        "shard_index": index,
        "class_names": list(CLASS_NAMES), "scene": scene.to_json(),
        "simgen_version": __version__, "mujoco_version": mujoco.__version__,
        "renderer": plan.renderer, "renderer_version": renderer_version(plan.renderer),
        "render_driver": render_driver(plan.renderer),
        "look": None if look is None else look.to_json(),
        "sensor": plan.to_json().get("sensor"),
        "render": plan.to_json(),
        "remake": render_command(plan.to_json(), REMAKE_OUT),
        **({"instances": True, "thing_classes": list(THING_CLASSES)} if plan.instances else {}),
    }


def render_shard(
    source: FrameSource, index: int, tick: Callable[[int], None] | None = None,
    then: int | None = None,
) -> dict:
    """Render shard ``index`` of ``source.plan`` to its final path, atomically.

    Args:
        source: the model, renderer and trajectory.
        index: shard index.
        tick: called with 1 after each frame (progress).
        then: the shard this source renders next, if known (its renderer may be opened
            meanwhile: :class:`FrameSource`).

    Returns:
        ``{"file", "frames", "sha256", "arrays"}`` of the finished shard (``arrays``: the
        sha256 of each dataset's bytes, :attr:`simgen.core.shards.ShardWriter.arrays`).
    """
    plan = source.plan
    source.start_shard(index, then)
    frames = plan.shard_frames(index)
    path = plan.out / shard_name(index)
    f = plan.formation
    labels = [] if source.labeler is not None else None
    with ShardWriter(path, len(frames), source.K, f.height, f.width,
                     shard_attrs(plan, index), instances=labels is not None,
                     lens=source.lens) as writer:
        for g in frames:
            pose, rgb, depth, seg = source.render(g)
            instance = None
            if labels is not None:
                body, yaw = drone_bodies(pose)
                labels.append(source.labeler.label(depth, seg, pose, source.K, body, yaw,
                                                   lens=source.lens))
                instance = labels[-1].instance
            writer.add_frame(rgb, depth, seg, pose, time=source.times[g], frame=g,
                             instance=instance)
            if tick is not None:
                tick(1)
        if labels is not None:
            writer.add_tables(instance_tables(source.labeler, labels))
        sha = writer.finalize()
    return {"file": path.name, "frames": len(frames), "sha256": sha, "arrays": writer.arrays}


def instance_tables(labeler, labels: list) -> dict[str, np.ndarray]:
    """The object table and 2-D boxes of a shard from its frames' labels
    (:class:`simgen.render.instances.FrameInstances`), as the schema's datasets."""
    seen = sorted({oid for fi in labels for oid in fi.boxes})
    ids, classes, names = labeler.table()
    row = {int(i): k for k, i in enumerate(ids)}
    pick = [row[oid] for oid in seen]
    boxes = np.zeros((len(labels), len(seen), 7), np.float32)
    for t, fi in enumerate(labels):
        for k, oid in enumerate(seen):
            boxes[t, k] = fi.boxes[oid] if oid in fi.boxes else labeler.box_at(oid, fi)
    cat = np.concatenate
    return {
        "object_id": np.array(seen, np.uint16).reshape(-1),
        "object_class": classes[pick].reshape(-1),
        "object_name": np.array([names[k].encode() for k in pick], "S64").reshape(-1),
        "object_box": boxes,
        "box_frame": cat([np.full(len(fi.ids), t, np.uint16) for t, fi in enumerate(labels)]),
        "box_camera": cat([fi.camera for fi in labels]),
        "box_id": cat([fi.ids for fi in labels]),
        "box_xyxy": cat([fi.xyxy for fi in labels]),
        "box_pixels": cat([fi.pixels for fi in labels]),
        "box_truncation": cat([fi.truncation for fi in labels]),
        "box_visibility": cat([fi.visibility for fi in labels]),
        "box_corners": cat([fi.corners for fi in labels]),
    }


def render_command(settings: dict, out: str | Path) -> str:
    """The ``simgen render`` command that remakes a dataset from its recorded settings
    (:meth:`RenderPlan.to_json`: a shard's ``render`` attr or ``dataset.json``'s): every
    formation flag, ``--frames-per-shard`` and ``--renderer`` (the field's default where the
    settings lack it), the look, plan and layout flags that differ from the defaults, ``--out``
    and ``--resume`` (complete shards are kept). The flags come from the settings' own fields."""
    from simgen.formations import formation_flags

    always = ("frames_per_shard", "renderer")
    shown = {name: settings.get(name, settings_field(RenderPlan, name).default) for name in always}
    parts = ["simgen render", *formation_flags(settings.get("formation", {}))]
    parts += command_flags(RenderPlan, shown)
    parts += command_flags(LookConfig, settings.get("look") or {}, changed_only=True)
    parts += command_flags(RenderPlan, settings, skip=(*always, "lens", "distortion"),
                           changed_only=True)
    if isinstance(lens := settings.get("lens"), dict):
        parts.append(f"--lens {lens['model']}")
        if lens.get("distortion"):
            parts.append(f"--distortion {' '.join(map(str, lens['distortion']))}")
    parts += sensor_flags(settings.get("sensor"), shown["renderer"])
    parts += command_flags(SceneConfig, settings.get("scene", {}), changed_only=True)
    parts += [f"--out {out}", "--resume"]
    return " ".join(parts)
