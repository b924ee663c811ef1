"""MuJoCo's classic OpenGL renderer: RGB, z-depth and segmentation of every camera."""

from __future__ import annotations

import numpy as np

from simgen.core.conventions import SKY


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
        ids = self._segment_ids()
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

    def _segment_ids(self) -> np.ndarray:
        """The segmentation pass of the current scene: (H, W) int32 scene geom index + 1 per
        pixel, 0 = nothing (rows top to bottom); the depth buffer lands in ``_zbuf``."""
        mj = self._mujoco
        self._segment_flags(True)
        mj.mjr_render(self._rect, self._scene, self._con)
        mj.mjr_readPixels(self._ids, self._zbuf, self._rect, self._con)
        # Segment id colour = scene geom index + 1 packed as r + 256 g + 65536 b; 0 = nothing.
        ids = self._ids[::-1].astype(np.int32)
        return ids[..., 0] | (ids[..., 1] << 8) | (ids[..., 2] << 16)

    def geom_ids(self, data, camera: int) -> np.ndarray:
        """(H, W) int32 model geom id seen at each pixel of ``camera``, -1 where none."""
        self._update(data, camera)
        ids = self._segment_ids()
        n = self._scene.ngeom
        lut = np.full(n + 1, -1, np.int32)
        for k in range(n):
            g = self._scene.geoms[k]
            if g.objtype == self._mujoco.mjtObj.mjOBJ_GEOM:
                lut[k + 1] = g.objid
        return lut[np.where(ids <= n, ids, 0)]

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


