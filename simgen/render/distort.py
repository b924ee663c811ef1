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

- ``rgb``: bicubic on a map :data:`SUPERSAMPLE` times finer each way, then the mean of each
  ``SUPERSAMPLE x SUPERSAMPLE`` block (antialiased where the lens squeezes the source, at the
  edges of a barrel or fisheye image; bicubic keeps 1-2 dB more of the pinhole's detail than
  bilinear, ``tests/test_lens.py``'s undistortion).
- ``seg`` (and the instance ids drawn from it): the nearest source pixel, so no label is
  mixed.
- ``depth``: z-depth along the optical axis, which the source shares with the output (same
  camera frame), at the output pixel's own ray. A surface's inverse z-depth is affine in
  pinhole pixel coordinates over a plane, so it is taken from the plane through the nearest
  source pixel and two more of its class and nearly its depth (:data:`SAME_SURFACE`): its
  neighbours along each axis on the output point's side where they qualify, else any two of
  its 5 x 5 window not in line with it: exact over planes, with the nearest source pixel's
  class. On a surface one source pixel wide the depth follows that line (exact along it);
  a pixel alone of its surface keeps its own depth. So
  ``backproject(depth, K, pose, Lens.rays(K))`` puts a ground pixel on the ground as exactly
  as the pinhole's depth does but on those slivers, off by the depth's change over half a
  source pixel (``tests/test_lens.py``).
"""

from __future__ import annotations

import cv2
import numpy as np

from simgen.core.conventions import intrinsics
from simgen.core.lens import Lens

#: Sub-samples per output pixel each way of the RGB map (2: four bicubic samples averaged).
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
        # the RGB map: SUPERSAMPLE^2 samples per output pixel, in OpenCV's fixed point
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
            fine = cv2.remap(rgb[i], *self._rgb_map, cv2.INTER_CUBIC,
                             borderMode=cv2.BORDER_REPLICATE)
            out_rgb[i] = cv2.resize(fine, (w, h), interpolation=cv2.INTER_AREA)
            out_seg[i] = seg[i].reshape(-1)[self._flat]
            out_depth[i] = self._depth(depth[i].reshape(-1), seg[i].reshape(-1))
        return out_rgb, out_depth, out_seg

    def _depth(self, depth: np.ndarray, seg: np.ndarray) -> np.ndarray:
        """(H, W) z-depth at every output ray from one flattened source image's depth and
        classes (module docstring: inverse depth on the plane of three same-surface pixels).
        Each step handles only the pixels the steps before left."""
        inv = np.zeros(depth.shape, np.float64)
        valid = depth > 0
        inv[valid] = 1.0 / depth[valid].astype(np.float64)
        flat = self._flat.reshape(-1)
        q0, c0 = inv[flat], seg[flat]
        est = q0.copy()  # the nearest pixel's: kept where no step below applies
        rest = np.flatnonzero(q0 > 0)

        def same(at: np.ndarray, q: np.ndarray, c: np.ndarray) -> np.ndarray:
            return (seg[at] == c) & (np.abs(inv[at] - q) <= SAME_SURFACE * q)

        # 1. the neighbours along each axis, the output point's side first
        for a, b, ta, tb in self._pairs:
            if not len(rest):
                break
            a, b = a.reshape(-1)[rest], b.reshape(-1)[rest]
            q, c = q0[rest], c0[rest]
            ok = same(a, q, c) & same(b, q, c)
            r, q = rest[ok], q[ok]
            est[r] = q + (inv[a[ok]] - q) * ta.reshape(-1)[r] + (inv[b[ok]] - q) * tb.reshape(-1)[r]
            rest = rest[~ok]
        # 2. the few left (a sliver, a corner): the first pair of its window's pixels of its
        # surface that spans a plane with it; 3. a surface one pixel wide: along the line
        if len(rest):
            n0, q, c = flat[rest], q0[rest], c0[rest]
            ny, nx = np.divmod(n0, self._ws)
            x, y = nx[:, None] + _AROUND[:, 0], ny[:, None] + _AROUND[:, 1]  # (n, 24)
            inside = (x >= 0) & (x < self._ws) & (y >= 0) & (y < len(inv) // self._ws)
            at = np.where(inside, y * self._ws + x, n0[:, None])
            ok = inside & (seg[at] == c[:, None]) \
                & (np.abs(inv[at] - q[:, None]) <= SAME_SURFACE * q[:, None])  # (n, 24)
            pair = ok[:, _PAIR_A] & ok[:, _PAIR_B]  # (n, pairs)
            first = pair.argmax(axis=1)
            planar = pair[np.arange(len(rest)), first]
            i, k = np.flatnonzero(planar), first[planar]
            a, b = _AROUND[_PAIR_A[k]], _AROUND[_PAIR_B[k]]  # (m, 2) offsets
            o = self._off.reshape(-1, 2)[rest[i]]
            det = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]  # the offset is alpha a + beta b
            alpha = (o[:, 0] * b[:, 1] - b[:, 0] * o[:, 1]) / det
            beta = (a[:, 0] * o[:, 1] - a[:, 1] * o[:, 0]) / det
            qa, qb = inv[at[i, _PAIR_A[k]]], inv[at[i, _PAIR_B[k]]]
            est[rest[i]] = q[i] + (qa - q[i]) * alpha + (qb - q[i]) * beta
            line = ok[:, _NEXT] & ~planar[:, None]  # (n, 8): the neighbours, axes first
            j = np.flatnonzero(line.any(axis=1))
            k = line[j].argmax(axis=1)
            d = _AROUND[_NEXT[k]]
            o = self._off.reshape(-1, 2)[rest[j]]
            t = (o * d).sum(axis=1) / (d * d).sum(axis=1)
            est[rest[j]] = q[j] + (inv[at[j, _NEXT[k]]] - q[j]) * t
        out = np.zeros(est.shape, np.float32)
        pos = est > 0
        out[pos] = 1.0 / est[pos]
        return out.reshape(self._flat.shape)


#: How far (source pixels) the few depths no neighbour pair serves look for two more pixels of
#: their surface: the 5 x 5 window of the nearest pixel.
REACH = 2
#: (24, 2) the window's offsets (dx, dy) but the centre.
_AROUND = np.array([(x, y) for y in range(-REACH, REACH + 1) for x in range(-REACH, REACH + 1)
                    if (x, y) != (0, 0)])
#: The pairs of window offsets (indices into _AROUND) not in line with the centre, the
#: nearest first.
_PAIR_A, _PAIR_B = np.array(sorted(
    ((i, j) for i in range(len(_AROUND)) for j in range(i + 1, len(_AROUND))
     if _AROUND[i, 0] * _AROUND[j, 1] - _AROUND[j, 0] * _AROUND[i, 1] != 0),
    key=lambda p: (np.abs(_AROUND[list(p)]).max(), np.abs(_AROUND[list(p)]).sum()))).T
#: The eight neighbours (indices into _AROUND), along the axes first.
_NEXT = np.array(sorted((i for i in range(len(_AROUND)) if np.abs(_AROUND[i]).max() == 1),
                        key=lambda i: np.abs(_AROUND[i]).sum()))


def _to_source(rays: np.ndarray, Ks: np.ndarray) -> np.ndarray:
    """(..., 2) source pinhole pixels of undistorted rays (..., 2)."""
    return np.stack([Ks[0, 0] * rays[..., 0] + Ks[0, 2], Ks[1, 1] * rays[..., 1] + Ks[1, 2]],
                    axis=-1)
