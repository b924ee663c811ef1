"""A lens's image from a wider pinhole render: one precomputed map per plan, every channel.

Under a lens that is not the pinhole (:mod:`simgen.core.lens`) the renderers draw a centred
pinhole of the same focal length that covers every ray of the distorted image
(:meth:`simgen.core.lens.Lens.source`), and :class:`LensMap` resamples it. Output pixel
``(u, v)`` sees the undistorted ray ``(x, y) = Lens.rays(K)[v, u]``, which lands on the source
pixel ``(fx x + cx_src, fy y + cy_src)``. :meth:`Lens.check` refuses a lens whose rays leave
the field the source can cover, and the source has a margin of two pixels beyond the widest
ray, so every output pixel has a source pixel and its four neighbours: a distorted image has
no invalid pixels that its pinhole would not have (depth 0 stays the sky's and beyond the far
plane's only).

- ``rgb``: bilinear on a map :data:`SUPERSAMPLE` times finer each way, then the mean of each
  ``SUPERSAMPLE x SUPERSAMPLE`` block (antialiased where the lens squeezes the source, at the
  edges of a barrel or fisheye image).
- ``seg`` (and the instance ids drawn from it): the nearest source pixel, so no label is
  mixed.
- ``depth``: z-depth along the optical axis, which the source shares with the output (same
  camera frame), at the output pixel's own ray. A surface's inverse z-depth is affine in
  pinhole pixel coordinates over a plane, so it is taken from the nearest source pixel and
  two of its neighbours of the same class and nearly the same depth (one along each axis, on
  the side of the output point where both qualify): exact over planes, with the nearest
  source pixel's class. Where no such pair exists (a one-pixel sliver, a depth edge) the
  nearest pixel's depth is taken. So ``backproject(depth, K, pose, Lens.rays(K))`` puts a
  ground pixel on the ground as exactly as the pinhole's depth does
  (``tests/test_lens.py``).
"""

from __future__ import annotations

import cv2
import numpy as np

from simgen.core.conventions import intrinsics
from simgen.core.lens import Lens

#: Sub-samples per output pixel each way of the RGB map (2: four bilinear samples averaged).
SUPERSAMPLE = 2
#: Neighbours whose inverse depth differs from the nearest pixel's by more than this share
#: are another surface (a depth edge): not interpolated across.
SAME_SURFACE = 0.1


class LensMap:
    """The resampling of a source pinhole render (N, H_src, W_src) to a lens's image (N, H, W).

    Args:
        lens: the lens (not the pinhole).
        K: (3, 3) the lens camera's intrinsics (the distorted image's ``K``).
        height, width: the distorted image's size.
        source: (fovy degrees, H_src, W_src) of the source pinhole (:meth:`Lens.source`).
    """

    def __init__(self, lens: Lens, K: np.ndarray, height: int, width: int,
                 source: tuple[float, int, int]) -> None:
        fovy, hs, ws = source
        self.lens, self.height, self.width = lens, int(height), int(width)
        self.source_shape = (int(hs), int(ws))
        Ks = intrinsics(fovy, hs, ws)
        # nearest source pixel and the offset to it, of every output pixel centre
        uv = _to_source(lens.rays(K, height, width), Ks)  # (H, W, 2)
        near = np.rint(uv).astype(np.int64)
        if (near.min(axis=(0, 1)) < 1).any() or near[..., 0].max() > ws - 2 \
                or near[..., 1].max() > hs - 2:
            raise ValueError(f"the {lens.model} image's rays leave its {hs}x{ws} source")
        self._flat = near[..., 1] * ws + near[..., 0]  # (H, W) into a flattened source image
        self._ws = ws
        self._off = uv - near  # (H, W, 2), in [-0.5, 0.5]
        sx = np.where(self._off[..., 0] >= 0, 1, -1)
        sy = np.where(self._off[..., 1] >= 0, 1, -1)
        # the four (horizontal, vertical) neighbour pairs, the output point's side first
        self._pairs = []
        for fx, fy in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
            hx, vy = sx * fx, sy * fy
            self._pairs.append((self._flat + hx, self._flat + vy * ws,
                                hx * self._off[..., 0], vy * self._off[..., 1]))
        # the RGB map: SUPERSAMPLE^2 samples per output pixel, bilinear in fixed point
        k = SUPERSAMPLE
        sub = (np.arange(k) + 0.5) / k - 0.5
        v, u = np.mgrid[0:height * k, 0:width * k].astype(np.float64)
        fine = np.stack([u // k + sub[(u % k).astype(int)],
                         v // k + sub[(v % k).astype(int)]], axis=-1)
        fuv = _to_source(lens.pixels_to_rays(fine, K), Ks).astype(np.float32)
        self._rgb_map = cv2.convertMaps(fuv[..., 0], fuv[..., 1], cv2.CV_16SC2)

    def __call__(self, rgb: np.ndarray, depth: np.ndarray, seg: np.ndarray,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The lens's images of one frame's source renders.

        Args:
            rgb: (N, H_src, W_src, 3) uint8; depth: (N, H_src, W_src) float32 metres, 0 =
                invalid; seg: (N, H_src, W_src) uint8.

        Returns:
            rgb (N, H, W, 3) uint8, depth (N, H, W) float32, seg (N, H, W) uint8.
        """
        n = len(rgb)
        h, w = self.height, self.width
        out_rgb = np.empty((n, h, w, 3), np.uint8)
        out_depth = np.empty((n, h, w), np.float32)
        out_seg = np.empty((n, h, w), np.uint8)
        for i in range(n):
            fine = cv2.remap(rgb[i], *self._rgb_map, cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REPLICATE)
            out_rgb[i] = cv2.resize(fine, (w, h), interpolation=cv2.INTER_AREA)
            out_seg[i] = seg[i].reshape(-1)[self._flat]
            out_depth[i] = self._depth(depth[i].reshape(-1), seg[i].reshape(-1))
        return out_rgb, out_depth, out_seg

    def nearest(self, image: np.ndarray) -> np.ndarray:
        """(..., H, W) the nearest source pixel of every output pixel of ``image`` (...,
        H_src, W_src): labels as they are."""
        flat = image.reshape(*image.shape[:-2], -1)
        return flat[..., self._flat]

    def _depth(self, depth: np.ndarray, seg: np.ndarray) -> np.ndarray:
        """(H, W) z-depth at every output ray from one flattened source image's depth and
        classes (module docstring: inverse depth, affine through three same-surface pixels)."""
        inv = np.zeros(depth.shape, np.float64)
        valid = depth > 0
        inv[valid] = 1.0 / depth[valid].astype(np.float64)
        q0, c0 = inv[self._flat], seg[self._flat]
        est = q0.copy()
        done = q0 <= 0
        for a, b, ta, tb in self._pairs:
            qa, qb = inv[a], inv[b]
            ok = (~done & (seg[a] == c0) & (seg[b] == c0)
                  & (np.abs(qa - q0) <= SAME_SURFACE * q0) & (np.abs(qb - q0) <= SAME_SURFACE * q0))
            est = np.where(ok, q0 + (qa - q0) * ta + (qb - q0) * tb, est)
            done |= ok
        # the few left (a sliver, a corner): any two of the eight neighbours that span a plane
        # with the nearest pixel, the closest pairs first
        est = est.reshape(-1)
        rest = np.flatnonzero(~done)
        for (ax, ay), (bx, by) in _NEIGHBOUR_PAIRS:
            if not len(rest):
                break
            n0, q, c = self._flat.reshape(-1)[rest], q0.reshape(-1)[rest], c0.reshape(-1)[rest]
            ny, nx = np.divmod(n0, self._ws)
            inside = ((nx + min(ax, bx) >= 0) & (nx + max(ax, bx) < self._ws)
                      & (ny + min(ay, by) >= 0) & (ny + max(ay, by) < len(inv) // self._ws))
            a = np.where(inside, n0 + ay * self._ws + ax, n0)
            b = np.where(inside, n0 + by * self._ws + bx, n0)
            qa, qb = inv[a], inv[b]
            ok = (inside & (seg[a] == c) & (seg[b] == c) & (np.abs(qa - q) <= SAME_SURFACE * q)
                  & (np.abs(qb - q) <= SAME_SURFACE * q))
            off = self._off.reshape(-1, 2)[rest[ok]]
            det = ax * by - bx * ay  # the offset is alpha a + beta b
            alpha = (off[:, 0] * by - bx * off[:, 1]) / det
            beta = (ax * off[:, 1] - ay * off[:, 0]) / det
            est[rest[ok]] = q[ok] + (qa[ok] - q[ok]) * alpha + (qb[ok] - q[ok]) * beta
            rest = rest[~ok]
        # a one-pixel line of its surface: along the line (exact in its direction)
        for ax, ay in _N8:
            if not len(rest):
                break
            n0, q, c = self._flat.reshape(-1)[rest], q0.reshape(-1)[rest], c0.reshape(-1)[rest]
            qa, ca = inv[n0 + ay * self._ws + ax], seg[n0 + ay * self._ws + ax]
            ok = (ca == c) & (np.abs(qa - q) <= SAME_SURFACE * q)
            off = self._off.reshape(-1, 2)[rest[ok]]
            t = (off[:, 0] * ax + off[:, 1] * ay) / (ax * ax + ay * ay)
            est[rest[ok]] = q[ok] + (qa[ok] - q[ok]) * t
            rest = rest[~ok]
        est = est.reshape(q0.shape)
        out = np.zeros(est.shape, np.float32)
        pos = est > 0
        out[pos] = 1.0 / est[pos]
        return out


#: How far (source pixels) the few depths no neighbour pair serves look for two more pixels of
#: their surface: the 5 x 5 window of the nearest pixel.
REACH = 2
_AROUND = [(x, y) for y in range(-REACH, REACH + 1) for x in range(-REACH, REACH + 1)
           if (x, y) != (0, 0)]
#: Pairs of the window's pixels (dx, dy) not in line with the centre, the closest first.
_NEIGHBOUR_PAIRS = sorted(
    ((a, b) for i, a in enumerate(_AROUND) for b in _AROUND[i + 1:]
     if a[0] * b[1] - b[0] * a[1] != 0),
    key=lambda p: (max(abs(p[0][0]), abs(p[0][1]), abs(p[1][0]), abs(p[1][1])),
                   abs(p[0][0]) + abs(p[0][1]) + abs(p[1][0]) + abs(p[1][1])))


#: The eight neighbours (dx, dy), along the axes first.
_N8 = sorted(((x, y) for y in (-1, 0, 1) for x in (-1, 0, 1) if (x, y) != (0, 0)),
             key=lambda d: abs(d[0]) + abs(d[1]))


def _to_source(rays: np.ndarray, Ks: np.ndarray) -> np.ndarray:
    """(..., 2) source pinhole pixels of undistorted rays (..., 2)."""
    return np.stack([Ks[0, 0] * rays[..., 0] + Ks[0, 2], Ks[1, 1] * rays[..., 1] + Ks[1, 2]],
                    axis=-1)
