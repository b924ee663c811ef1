"""MuJoCo's Filament renderer (``mujoco.mjrf``): physically based RGB, z-depth and segmentation.

Filament draws the harbour with physically based materials, a photometric sun with soft-edged
shadow maps, image-based sky light, screen-space ambient occlusion, height fog and a tone
mapper; its look comes from the model (materials, lights and ``<custom>`` ``filament.*``
flags, see :mod:`simgen.harbour.look`). It runs headless on Vulkan (Mesa's lavapipe on a CPU
machine); :func:`simgen.render.backend.filament_problem` checks that before anything starts.

Three draw modes per camera, into two render targets that stack the cameras' views
vertically (mjrf takes one read-back per render call, so a frame is two calls), each with a
one-row strip below the views for the *Draw order*'s spare requests:

- RGB8 target: the lit colour views, then the ``DRAW_MODE_SEGMENTATION_BY_ID`` views;
- R32F target: the ``DRAW_MODE_DEPTH`` views.

Data passes run without post-processing, sky, haze or shadows, so ids and depths are exact.

Shadows: each lit view rasterizes the sun's 2048-texel shadow map of what it sees, and the
flat land and the sea filled most of it while they can shadow nothing above them. The
physically based harbour builds them with MuJoCo's ``castshadow="false"`` (water, apron,
pavement, hinterland, roads, foam; the quay wall still casts), which mjrf honours: they stay
out of the shadow maps and still receive every shadow. Measured on the same frames (240 x 320, five
cameras, Mesa 25.0.7, fresh processes alternated): 1.70 -> 1.95 frames/s (-15 % wall time,
-18 % CPU seconds a frame); depth and ids byte-identical; 0.01 % of the RGB values move by
more than 8 levels, at the far field where the shadow map's depth bias meets the ground
(``tests/test_render_shadowless.py``). A shard records it as ``look_revision``
(:data:`simgen.harbour.look.LOOK_REVISION`).

Depth: ``DRAW_MODE_DEPTH`` is reversed-Z window depth over the finite near and far planes
(1 at near, 0 at far and for the sky), the encoding of the classic renderer's
``mjDEPTH_ZEROFAR``: ``z = n f / (n + d (f - n))``. Measured against the classic renderer on
the same poses: median error 0.18 mm, 99.99 % of pixels within 1 % (tests/test_render_filament).

Segmentation: each geom's renderable carries a segmentation id (geom id + 1 in MuJoCo 4.0.1;
read from the renderables here, not assumed), packed ``r + 256 g + 65536 b``; 0 = nothing.

Draw order: where two renderables' surfaces meet a pixel at one depth, the one Filament draws
later or first decides the pixel, and Filament orders the draws of one depth bucket by their
material instances, in the order mjrf made them. mjrf makes them in its scene's iteration
order, a hash set of the renderables' addresses, and each render call destroys the instances
it did not use, so that the frame's two calls (below) made every instance again, call after
call, in an order that moved with the heap from process to process: one depth or id in about
one shard in twenty came out either way (docs/notes/renderer-race.md). Here each call also
draws one pixel of every draw mode it lacks (``spare`` requests), so no instance is destroyed
after the first, and before the first frame the renderables leave the scene and come back one
at a time in geom order, each followed by a one-pixel render of every mode: the instances,
and with them the order of the draws, follow the model. That costs about 0.5 s when a
renderer opens (49 renderables) and nothing measurable a frame.

Determinism: depth and ids are byte-identical between renders. RGB is not: every render
draws its noise (dithering, the ambient-occlusion and shadow sampling) from the Filament
engine's random generator, which starts from the same seed in every new context and has no
reset (``filament.dithering`` and ``filament.aa.tsaa`` have no effect in MuJoCo 4.0.1; a new
scene, view or render target in the same context goes on with the same generator; measured).
Render k of a fresh context has the same bytes in every process, so every shard is rendered
by a fresh renderer, and a shard's bytes depend on the shard alone, whatever the number of
workers. A context is bound to the thread that made it, and each has its own generator: a
renderer made and used in a thread of its own (:class:`ThreadedRenderer`) draws the same
bytes, which lets one process open the next shard's renderer while this shard's frames are
drawn (:class:`simgen.render.FrameSource`).

Memory: a context and the model it uploads take about 400 MB while open (the harbour's 94 MB of
textures as images with mipmaps, lavapipe's pipelines, the targets);
:meth:`FilamentRenderer.close` frees them and hands the freed heap back
(:func:`~simgen.render.backend.release_freed_memory`; without it the freed blocks stayed mapped
and fragmented, and every shard added 20-40 MB more); a context opened and closed without a
render leaves nothing after the first. What lavapipe before Mesa 25 never frees (measured on
Mesa 22.3, Debian 12's own, with LLVM 15) comes from its uniform inlining: every time Filament
binds a pipeline of its screen-space ambient occlusion (once per lit view), that lavapipe
compiles a new fragment shader with the bound uniform values folded in (a new LLVM module, JIT
code and NIR) and keeps no reference to it: nothing frees it, not even destroying the context.
That is about 1.5 MB per lit view whatever the image size: 7.5 MB a frame of five lit views,
and an LLVM compile per view. ``filament.ao.enabled 0`` stops it but changes the look; nothing
else tried did. Mesa 25's lavapipe keeps its inlined shaders in a cache keyed by the uniform
values: measured on 25.0.7 (Debian 12 backports), 0.7 MB a frame over the first 30 frames,
then flat, with the same pixels (depth and ids byte for byte; RGB off by 1 level in 2 of the
1.15 million values of a five-camera 240 x 320 frame). That is the driver
``scripts/setup.sh`` installs and the look is pinned to (``tests/test_look_pinned.py``). On
an older lavapipe (or one whose version cannot be read) a process renders at most
:func:`frames_per_process` frames, then a fresh one takes over.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from simgen.core.conventions import SKY, pose_from_mujoco
from simgen.harbour.look import BLOOM_FLAG, bloom
from simgen.render.backend import RenderError, release_freed_memory, render_driver
from simgen.render.vulkan import FRAMES_PER_PROCESS, driver_frames_per_process

#: Environment variable that overrides :func:`frames_per_process` (a positive integer).
FRAMES_PER_PROCESS_ENV = "SIMGEN_FILAMENT_FRAMES_PER_PROCESS"


def frames_per_process() -> int | None:
    """Frames one process renders before it is replaced; None: no bound.

    ``$SIMGEN_FILAMENT_FRAMES_PER_PROCESS`` if set; else what
    :func:`simgen.render.vulkan.driver_frames_per_process` gives for the driver Filament draws
    with (a bound of :data:`FRAMES_PER_PROCESS` only on a lavapipe older than Mesa 25).

    Raises:
        RenderError: the variable is not a positive integer.
    """
    text = os.environ.get(FRAMES_PER_PROCESS_ENV)
    if text is not None:
        if not text.strip().isdigit() or int(text) < 1:
            raise RenderError(f"${FRAMES_PER_PROCESS_ENV}={text!r} is not a positive integer; "
                              f"unset it or set a frame count such as {FRAMES_PER_PROCESS}")
        return int(text)
    return driver_frames_per_process(render_driver("filament"))


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Filament prints its engine banner on stdout at every context: keep stdout for ours."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


#: Draw mode name -> the name of its ``mjrf.DrawMode`` member (mjrf is imported late).
_MODES = {"rgb": "DRAW_MODE_DEFAULT", "seg": "DRAW_MODE_SEGMENTATION_BY_ID",
          "depth": "DRAW_MODE_DEPTH"}


def _bloom_strength(model) -> float:
    """The look's bloom strength (:data:`simgen.harbour.look.BLOOM_FLAG`), 0 without one."""
    import mujoco

    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, BLOOM_FLAG)
    return 0.0 if i < 0 else float(model.numeric_data[model.numeric_adr[i]])


class FilamentRenderer:
    """Renders RGB, z-depth and segmentation of every camera of a compiled model with Filament.

    Same interface as :class:`simgen.render.classic.MultiCameraRenderer`: use as a context
    manager; :meth:`close` is safe after a failed ``__init__``.

    Args:
        model: compiled ``mujoco.MjModel``; its cameras are the views.
        height, width: image size.
        geom_class: (ngeom,) uint8 class of every model geom.
    """

    def __init__(self, model, height: int, width: int, geom_class: np.ndarray) -> None:
        from mujoco import mjrf

        self._ctx = None
        self._keep: list = []
        self._calls: list = []
        self.model, self.height, self.width = model, int(height), int(width)
        self.geom_class = np.asarray(geom_class, dtype=np.uint8)
        extent = float(model.stat.extent)
        self.near = float(model.vis.map.znear * extent)
        self.far = float(model.vis.map.zfar * extent)
        self._mjrf = mjrf
        try:
            with _quiet_stdout():
                self._ctx = mjrf.Context(mjrf.ContextConfig(
                    graphics_api=mjrf.GraphicsApi.GRAPHICS_API_VULKAN))
        except Exception as e:
            raise RenderError(f"cannot start the Filament renderer ({e}); install Vulkan "
                              "(Debian: apt-get install mesa-vulkan-drivers libvulkan1) or use "
                              "--renderer classic") from None
        try:
            self._resources = mjrf.ModelResources(self._ctx, model)
            self._scene = self._ctx.create_scene(mjrf.SceneParams())
            self._scene.configure_from_model(model)
            self._lights = mjrf.ModelLights(self._scene, self._resources)
            self._renderables = mjrf.ModelRenderables(self._scene, self._resources)
            self._id_lut()
            self._targets()
            self._ordered = False
            self._bloom = _bloom_strength(model)
        except BaseException:
            # Freed here, in the context's thread: the error's traceback keeps this object,
            # and the last reference may go in another thread (ThreadedRenderer).
            self.close()
            raise

    @property
    def num_cameras(self) -> int:
        return self.model.ncam

    def _id_lut(self) -> None:
        """Packed segmentation id -> class, from every geom's renderable."""
        import mujoco

        ids = np.full(self.model.ngeom, -1, np.int64)
        for g in range(self.model.ngeom):
            renderable = self._renderables.get_renderable(mujoco.mjtObj.mjOBJ_GEOM, g, -1)
            if renderable is not None:
                ids[g] = renderable.get_material().segmentation_id & 0xFFFFFF
        self._id_class = np.full(int(max(ids.max(), 0)) + 2, SKY, np.uint8)  # 0 = nothing
        for g in np.flatnonzero(ids >= 0):
            self._id_class[ids[g]] = self.geom_class[g]

    def _request(self, target, mode: str, row: int, height: int, spare: bool = False):
        """A render request of draw ``mode`` into rows ``row`` (from the bottom) to
        ``row + height`` of ``target``: the lit colour with every effect, or an exact data pass
        (no post-processing, sky, haze, shadows or reflections). A ``spare`` request only
        keeps its mode's material instances in use (module docstring, *Draw order*): one
        pixel, and the lit colour without the effects, which leave the instances as they are."""
        mjrf = self._mjrf
        rq = mjrf.RenderRequest()
        rq.scene, rq.target = self._scene, target
        rq.draw_mode = getattr(mjrf.DrawMode, _MODES[mode])
        rq.viewport.left, rq.viewport.bottom = 0, row
        rq.viewport.width, rq.viewport.height = (1 if spare else self.width), height
        if mode != "rgb":  # exact ids and depths: no tone mapping, sky, haze or shadows
            rq.post_processing = False
            rq.skybox = rq.haze = rq.shadows = rq.reflections = False
        elif spare:  # reflections stay: they choose a box's material instance
            rq.post_processing = False
            rq.skybox = rq.haze = rq.shadows = False
        return rq

    def _targets(self) -> None:
        """The two stacked targets and one render request per (camera, draw mode), and below
        each target's views one-row strips of the draw modes its call lacks (module docstring,
        *Draw order*)."""
        mjrf = self._mjrf
        h, w, n = self.height, self.width, self.num_cameras
        for fmt, passes in ((mjrf.PixelFormat.PIXEL_FORMAT_RGB8, ("rgb", "seg")),
                            (mjrf.PixelFormat.PIXEL_FORMAT_R32F, ("depth",))):
            views = [(p, i) for p in passes for i in range(n)]
            spare = [m for m in _MODES if m not in passes]
            rows = len(spare) + len(views) * h
            colour = fmt == mjrf.PixelFormat.PIXEL_FORMAT_RGB8
            buffer = np.zeros((rows, w, 3) if colour else (rows, w),
                              np.uint8 if colour else np.float32)
            target = self._ctx.create_render_target(mjrf.RenderTargetConfig(
                width=w, height=rows, color_format=fmt,
                depth_format=mjrf.PixelFormat.PIXEL_FORMAT_DEPTH32F))
            target.resize(w, rows)
            read = mjrf.ReadRequest(target=target)
            read.set_buffer(buffer)
            requests, where = [], {}
            for j, (p, i) in enumerate(views):
                requests.append((i, self._request(target, p, len(spare) + j * h, h)))
                top = (len(views) - 1 - j) * h  # viewport j from the bottom; read-back top first
                where[(p, i)] = slice(top, top + h)
            requests += [(0, self._request(target, m, k, 1, spare=True))
                         for k, m in enumerate(spare)]
            self._keep += [target, read]
            self._calls.append((requests, read, buffer, where))

    def _order_materials(self, data) -> None:
        """Create every renderable's material instances in geom order (module docstring,
        *Draw order*): each renderable taken out of the scene, then put back one at a time,
        each time followed by a render of every draw mode into a small target of its own."""
        import mujoco

        mjrf = self._mjrf
        target = self._ctx.create_render_target(mjrf.RenderTargetConfig(
            width=1, height=len(_MODES), color_format=mjrf.PixelFormat.PIXEL_FORMAT_RGB8,
            depth_format=mjrf.PixelFormat.PIXEL_FORMAT_DEPTH32F))
        target.resize(1, len(_MODES))
        read = mjrf.ReadRequest(target=target)
        buffer = np.zeros((len(_MODES), 1, 3), np.uint8)  # kept while mjrf writes it
        read.set_buffer(buffer)
        self._keep += [target, read]
        camera = self._camera(data, 0)
        requests = [self._request(target, m, k, 1, spare=True) for k, m in enumerate(_MODES)]
        for rq in requests:
            rq.camera = camera
        kinds = ((mujoco.mjtObj.mjOBJ_GEOM, self.model.ngeom),
                 (mujoco.mjtObj.mjOBJ_SITE, self.model.nsite))
        renderables = [r for kind, count in kinds for i in range(count)
                       if (r := self._renderables.get_renderable(kind, i, -1)) is not None]
        for r in renderables:
            self._scene.remove_renderable(r)
        for r in renderables:
            self._scene.add_renderable(r)
            self._ctx.wait_for_frame(self._ctx.render(requests, [read]))

    def _camera(self, data, i: int):
        """``mjrf.Camera`` of model camera ``i``: OpenCV pose -> position, forward, up."""
        pose = pose_from_mujoco(data.cam_xpos[i], data.cam_xmat[i])
        c = self._mjrf.Camera()
        c.pos, c.forward, c.up = pose[:3, 3], pose[:3, 2], -pose[:3, 1]
        half = self.near * math.tan(math.radians(float(self.model.cam_fovy[i])) / 2.0)
        c.frustum_near, c.frustum_far = self.near, self.far
        c.frustum_top, c.frustum_bottom = half, -half
        c.frustum_center, c.frustum_width = 0.0, 0.0  # width from the viewport's aspect
        return c

    def render(self, data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All cameras: rgb (N, H, W, 3) uint8, depth (N, H, W) float32 metres (0 = no
        geometry), seg (N, H, W) uint8 class."""
        if self._ctx is None:
            raise RuntimeError("the Filament renderer is closed")
        self._lights.update(data)
        self._renderables.update(data)
        if not self._ordered:
            self._order_materials(data)
            self._ordered = True
        cameras = [self._camera(data, i) for i in range(self.num_cameras)]
        views: dict[tuple[str, int], np.ndarray] = {}
        for requests, read, buffer, where in self._calls:
            for i, rq in requests:
                rq.camera = cameras[i]
            self._ctx.wait_for_frame(self._ctx.render([rq for _, rq in requests], [read]))
            # Views of the read-back buffers: each target has its own, and the stacks below copy.
            views.update({key: buffer[rows] for key, rows in where.items()})
        n = self.num_cameras
        rgb = bloom(np.stack([views[("rgb", i)] for i in range(n)]), self._bloom)
        packed = np.stack([views[("seg", i)] for i in range(n)]).astype(np.int32)
        ids = packed[..., 0] | (packed[..., 1] << 8) | (packed[..., 2] << 16)
        seg = self._id_class[np.where(ids < len(self._id_class), ids, 0)]
        d = np.stack([views[("depth", i)] for i in range(n)]).astype(np.float64)
        depth = self.near * self.far / (self.near + d * (self.far - self.near))
        depth[(d <= 0.0) | (ids == 0)] = 0.0  # sky and beyond the far plane: invalid
        return rgb, depth.astype(np.float32), seg

    def close(self) -> None:
        """Free every Filament object, the context last, and hand the freed heap back to the
        system (safe twice or after a failed init)."""
        if self._ctx is None and not self._keep:
            return
        for obj in reversed(self._keep):
            free = getattr(obj, "free", None)
            if free is not None:
                free()
        self._keep, self._calls = [], []
        for name in ("_renderables", "_lights", "_scene", "_resources"):
            setattr(self, name, None)
        self._ctx = None
        release_freed_memory()

    def __enter__(self) -> FilamentRenderer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class ThreadedRenderer:
    """A :class:`FilamentRenderer` that lives in a thread of its own, made there at once.

    Filament binds a context to the thread that made it (any other thread that calls it is
    refused: "This thread has not been adopted", which aborts the process), so every call of
    this renderer, its close included, runs in that one thread. mjrf releases the GIL while it
    draws, so the caller goes on meanwhile: :class:`simgen.render.FrameSource` opens the next
    shard's renderer and draws its first frame (the slow one: the context's texture uploads)
    while the current shard's frames are drawn. Each context has its own noise sequence
    (module docstring), so a frame's bytes are the same as from a renderer of the caller's
    thread (``tests/test_render_filament.py``).

    Args: as :class:`FilamentRenderer`'s. An error of the renderer's start is raised by the
    first :meth:`submit` or :meth:`render`.
    """

    def __init__(self, model, height: int, width: int, geom_class: np.ndarray) -> None:
        self._thread = ThreadPoolExecutor(1, thread_name_prefix="filament")
        self._renderer: FilamentRenderer | None = None
        self._opened = self._thread.submit(self._open, model, height, width, geom_class)
        self.model = model

    def _open(self, model, height: int, width: int, geom_class: np.ndarray) -> None:
        self._renderer = FilamentRenderer(model, height, width, geom_class)

    @property
    def num_cameras(self) -> int:
        return self.model.ncam

    def submit(self, data) -> Future:
        """Draw ``data``'s frame in the renderer's thread; the future's result is
        :meth:`FilamentRenderer.render`'s. ``data`` must stay as it is until then."""
        if self._thread is None:
            raise RuntimeError("the Filament renderer is closed")
        return self._thread.submit(self._render, data)

    def _render(self, data):
        self._opened.result()  # re-raises the start's error
        return self._renderer.render(data)

    def render(self, data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`FilamentRenderer.render`, drawn in the renderer's thread."""
        return self.submit(data).result()

    def close(self) -> None:
        """Free the renderer in its thread and end the thread (safe twice, after a failed
        start, and while a frame is still being drawn: that one is finished first)."""
        if self._thread is None:
            return
        self._thread.submit(self._close).result()
        self._thread.shutdown()
        self._thread = None

    def _close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> ThreadedRenderer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
