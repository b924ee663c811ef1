"""Camera lenses as OpenCV calibrates them: the pinhole, Brown-Conrady and fisheye models.

A lens maps a camera-frame direction, given as normalized pinhole coordinates
``(x, y) = (X / Z, Y / Z)``, to the distorted normalized coordinates ``(x', y')`` of the pixel
``u = fx x' + cx, v = fy y' + cy`` that sees it. Both distortion models are OpenCV's own, with
its coefficient order, so a shard's ``K`` and ``distortion`` go to ``cv2.projectPoints``,
``cv2.undistortPoints`` and ``cv2.undistort`` (Brown-Conrady) or ``cv2.fisheye.*`` (fisheye)
as they are:

- ``brown-conrady`` (``k1 k2 p1 p2 [k3]``), OpenCV's ``calib3d`` model without the rational
  and thin-prism terms: with ``r^2 = x^2 + y^2``,
  ``x' = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)`` and
  ``y' = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y``;
- ``fisheye`` (``k1 k2 k3 k4``), OpenCV's ``cv2.fisheye`` (Kannala-Brandt): with
  ``theta = atan(r)``, ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 +
  k4 theta^8)`` and ``(x', y') = (theta_d / r) (x, y)``.

A polynomial lens folds back somewhere outside its calibrated field (its radial mapping turns
and decreases); :meth:`Lens.check` refuses a lens that folds inside the image, and beyond the
fold :meth:`Lens.distort` continues the mapping along a straight line, so points far outside
the image project outside it instead of folding back in (inside the image the mapping is
OpenCV's, exactly).

``depth`` under any lens stays the z-depth along the optical axis of the point a pixel sees:
a pixel ``(u, v)`` sees the world point ``pose @ (z x, z y, z, 1)`` with ``(x, y)`` its
undistorted ray (:meth:`Lens.rays`), which :func:`simgen.core.conventions.backproject` takes
as ``rays``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from simgen.core import portable
from simgen.core.errors import UsageError

#: Lens models of ``simgen render --lens``.
LENSES: tuple[str, ...] = ("pinhole", "brown-conrady", "fisheye")
#: How many coefficients each model takes (``--distortion``), in OpenCV's order.
COEFFICIENTS: dict[str, tuple[int, ...]] = {"pinhole": (0,), "brown-conrady": (4, 5),
                                            "fisheye": (4,)}
COEFFICIENT_NAMES: dict[str, str] = {"pinhole": "", "brown-conrady": "k1 k2 p1 p2 [k3]",
                                     "fisheye": "k1 k2 k3 k4"}
#: The ``--camera drone`` lens: a 1-inch 20 MP mapping camera of 84 deg diagonal field (the
#: class of DJI's Phantom 4 RTK and Mavic 3 Enterprise), whose published photogrammetric
#: calibrations show mild barrel distortion of this size: 3.2 % at the image corner, tangential
#: terms below 1e-3.
DRONE_LENS: tuple[str, tuple[float, ...]] = ("brown-conrady", (-0.105, 0.065, 0.0004, -0.0003,
                                                                -0.015))
#: The widest ray a lens may ask of the pinhole render it is resampled from: 75 deg off the
#: optical axis (a pinhole image that wide is 3.7 focal lengths from centre to edge; beyond
#: that its pixels thin out faster than any resampling can hide).
MAX_SOURCE_HALF_ANGLE_DEG = 75.0
#: The radial mapping is sampled this finely (in ``r`` or ``theta``) to find where it folds.
_FOLD_SAMPLES = 20001
#: ``r`` (Brown-Conrady) searched for a fold up to this (87 deg off axis).
_R_SEARCH = 20.0
#: Newton steps of the inverse mapping; it converges quadratically (residual < 1e-12).
_NEWTON_STEPS = 12


@dataclass(frozen=True)
class Lens:
    """A lens model and its coefficients in OpenCV's order (``()`` for the pinhole).

    Args:
        model: one of :data:`LENSES`.
        distortion: ``k1 k2 p1 p2 [k3]`` (Brown-Conrady) or ``k1 k2 k3 k4`` (fisheye).

    Raises:
        UsageError: an unknown model, the wrong number of coefficients, or one not finite.
    """

    model: str = "pinhole"
    distortion: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.model not in LENSES:
            raise UsageError(f"--lens {self.model!r} is not one of: {', '.join(LENSES)}")
        d = tuple(float(c) for c in self.distortion)
        if len(d) not in COEFFICIENTS[self.model]:
            if self.model == "pinhole":
                raise UsageError(f"--distortion {' '.join(f'{c:g}' for c in d)}: a pinhole "
                                 "has none; give --lens brown-conrady or fisheye")
            raise UsageError(f"--distortion {' '.join(f'{c:g}' for c in d) or '(none)'}: "
                             f"--lens {self.model} takes {COEFFICIENT_NAMES[self.model]}")
        if not all(math.isfinite(c) for c in d):
            raise UsageError(f"--distortion {' '.join(f'{c:g}' for c in d)}: every "
                             "coefficient must be a finite number")
        object.__setattr__(self, "distortion", d)

    # ---- what OpenCV takes
    @property
    def is_pinhole(self) -> bool:
        """True where the lens draws the pinhole's pixels: the pinhole, or Brown-Conrady
        with every coefficient 0 (a fisheye of zero coefficients is the equidistant
        ``theta_d = theta``, not a pinhole)."""
        return self.model != "fisheye" and not any(self.distortion)

    def opencv(self) -> np.ndarray:
        """The ``distCoeffs`` OpenCV takes: (5,) ``k1 k2 p1 p2 k3`` (Brown-Conrady, ``k3``
        0 where not given; also the pinhole's, all 0) or (4,) ``k1..k4`` (fisheye)."""
        d = list(self.distortion)
        if self.model == "fisheye":
            return np.array(d, np.float64)
        return np.array((d + [0.0] * 5)[:5], np.float64)

    def to_json(self) -> dict:
        return {"model": self.model, "distortion": list(self.distortion)}

    # ---- the radial mapping
    def _radial(self, rho: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distorted radius, its derivative) at ``rho``: ``r`` (Brown-Conrady, the pinhole)
        or ``theta`` (fisheye), without the continuation past the fold."""
        k = self.opencv()
        if self.model == "fisheye":
            t2 = rho * rho
            poly = 1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3])))
            slope = 1 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])))
            return rho * poly, slope
        r2 = rho * rho
        poly = 1 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]))
        slope = 1 + r2 * (3 * k[0] + r2 * (5 * k[1] + r2 * 7 * k[4]))
        return rho * poly, slope

    def _rho_limit(self) -> float:
        """Where the radial mapping stops increasing (``r`` or ``theta``); the search's end
        where it never does."""
        return _fold(self.model, self.distortion)

    def _rho_of(self, r: np.ndarray) -> np.ndarray:
        return portable.arctan(r) if self.model == "fisheye" else r

    def _radius_of(self, rho: np.ndarray) -> np.ndarray:
        return portable.tan(rho) if self.model == "fisheye" else rho

    def _radial_continued(self, rho: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The radial mapping, continued past its fold along its tangent there (a slope of at
        least 1e-3, so it keeps increasing)."""
        lim = self._rho_limit()
        g, dg = self._radial(np.minimum(rho, lim))
        g_lim, dg_lim = self._radial(np.array(lim))
        slope = max(float(dg_lim), 1e-3)
        past = rho > lim
        return (np.where(past, g_lim + slope * (rho - lim), g),
                np.where(past, slope, dg))

    # ---- points
    def distort(self, xy: np.ndarray) -> np.ndarray:
        """Distorted normalized coordinates (..., 2) of undistorted ones ``xy`` (..., 2)
        (``X / Z, Y / Z``); OpenCV's mapping inside the fold, its tangent beyond."""
        xy = np.asarray(xy, np.float64)
        if self.is_pinhole:
            return xy.copy()
        x, y = xy[..., 0], xy[..., 1]
        r = np.hypot(x, y)
        rho = self._rho_of(r)
        g, _ = self._radial_continued(rho)
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(r > 1e-12, g / np.where(r > 1e-12, r, 1.0), 1.0)
        out = xy * scale[..., None]
        if self.model == "brown-conrady":
            k = self.opencv()
            p1, p2 = k[2], k[3]
            # tangential terms of the point pulled in to the fold's radius (bounded beyond it)
            lim = self._rho_limit()
            pull = np.where(r > lim, lim / np.maximum(r, 1e-300), 1.0)
            xc, yc = x * pull, y * pull
            r2 = xc * xc + yc * yc
            out[..., 0] += 2 * p1 * xc * yc + p2 * (r2 + 2 * xc * xc)
            out[..., 1] += p1 * (r2 + 2 * yc * yc) + 2 * p2 * xc * yc
        return out

    def undistort(self, xy_d: np.ndarray) -> np.ndarray:
        """Undistorted normalized coordinates (..., 2) of distorted ones (the inverse of
        :meth:`distort`; Newton's method, from the radial inverse)."""
        xy_d = np.asarray(xy_d, np.float64)
        if self.is_pinhole:
            return xy_d.copy()
        # 1. radial inverse: solve g(rho) = |xy_d| on the increasing (continued) mapping
        rd = np.hypot(xy_d[..., 0], xy_d[..., 1])
        rho = rd.copy() if self.model == "brown-conrady" else np.minimum(rd, 1.5)
        for _ in range(_NEWTON_STEPS):
            g, dg = self._radial_continued(rho)
            rho = np.maximum(rho - (g - rd) / np.maximum(dg, 1e-3), 0.0)
        if self.model == "fisheye":
            rho = np.minimum(rho, np.pi / 2 - 1e-9)
        r = self._radius_of(rho)
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(rd > 1e-12, r / np.where(rd > 1e-12, rd, 1.0), 1.0)
        xy = xy_d * scale[..., None]
        if self.model == "brown-conrady" and (self.distortion[2] or self.distortion[3]):
            # 2. the tangential terms: Newton on the full mapping, numeric Jacobian
            for _ in range(4):
                f = self.distort(xy) - xy_d
                e = 1e-7
                jx = (self.distort(xy + [e, 0.0]) - self.distort(xy - [e, 0.0])) / (2 * e)
                jy = (self.distort(xy + [0.0, e]) - self.distort(xy - [0.0, e])) / (2 * e)
                det = jx[..., 0] * jy[..., 1] - jy[..., 0] * jx[..., 1]
                det = np.where(np.abs(det) > 1e-12, det, 1e-12)
                dx = (jy[..., 1] * f[..., 0] - jy[..., 0] * f[..., 1]) / det
                dy = (jx[..., 0] * f[..., 1] - jx[..., 1] * f[..., 0]) / det
                xy = xy - np.stack([dx, dy], axis=-1)
        return xy

    def project(self, points: np.ndarray, K: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) (u, v) of camera-frame points (..., 3) (OpenCV axes), as
        ``cv2.projectPoints`` (or ``cv2.fisheye.projectPoints``) with this lens; NaN for
        points at or behind the camera (z <= 1e-9)."""
        p = np.asarray(points, np.float64)
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = p[..., :2] / z[..., None]
        xy = self.distort(np.where((z > 1e-9)[..., None], xy, 0.0))
        uv = np.stack([K[0, 0] * xy[..., 0] + K[0, 1] * xy[..., 1] + K[0, 2],
                       K[1, 1] * xy[..., 1] + K[1, 2]], axis=-1)
        uv[z <= 1e-9] = np.nan
        return uv

    def pixels_to_rays(self, uv: np.ndarray, K: np.ndarray) -> np.ndarray:
        """Undistorted normalized coordinates (..., 2) of pixels ``uv`` (..., 2): the ray
        ``(x, y, 1)`` each pixel sees, as ``cv2.undistortPoints``."""
        uv = np.asarray(uv, np.float64)
        yd = (uv[..., 1] - K[1, 2]) / K[1, 1]
        xd = (uv[..., 0] - K[0, 2] - K[0, 1] * yd) / K[0, 0]
        return self.undistort(np.stack([xd, yd], axis=-1))

    def rays(self, K: np.ndarray, height: int, width: int) -> np.ndarray:
        """(H, W, 2) float64, read-only: the undistorted ray ``(x, y)`` (``z`` = 1) of every
        pixel centre, so the point a pixel of z-depth ``d`` sees is ``d (x, y, 1)``. Kept for
        the last few lenses, intrinsics and sizes asked (every frame of a shard asks the same;
        the inversion takes up to a third of a second at 480 x 640)."""
        return _pixel_rays(self, np.asarray(K, np.float64).tobytes(), int(height), int(width))

    # ---- what a render needs
    def check(self, K: np.ndarray, height: int, width: int) -> None:
        """Refuse a lens the renderer cannot draw at ``K`` and this size, in one line.

        Raises:
            UsageError: the radial mapping folds back inside the image (it must increase
                over every pixel's radius), or a pixel's ray lies more than
                :data:`MAX_SOURCE_HALF_ANGLE_DEG` off the axis.
        """
        if self.is_pinhole:
            return
        coeffs = " ".join(f"{c:g}" for c in self.distortion)
        corners = _border(height, width)
        yd = (corners[:, 1] - K[1, 2]) / K[1, 1]
        xd = (corners[:, 0] - K[0, 2]) / K[0, 0]
        rd_image = float(np.hypot(xd, yd).max())
        lim = self._rho_limit()
        g_lim, _ = self._radial(np.array(lim))
        tangential = 0.0 if self.model == "fisheye" else 3 * (abs(self.opencv()[2])
                                                               + abs(self.opencv()[3]))
        if lim < _search_end(self.model) and rd_image * (1 + tangential) >= float(g_lim):
            off = math.degrees(math.atan(float(self._radius_of(np.array(lim)))))
            raise UsageError(
                f"--distortion {coeffs}: the {self.model} mapping folds back {off:.0f} deg off "
                f"the axis, inside the {height}x{width} image (its radius reaches "
                f"{float(g_lim):.3f} of the {rd_image:.3f} the image corner needs): give "
                "smaller coefficients or a narrower --fovy")
        rays = self.pixels_to_rays(corners, K)
        half = math.degrees(math.atan(float(np.hypot(rays[:, 0], rays[:, 1]).max())))
        if half > MAX_SOURCE_HALF_ANGLE_DEG:
            raise UsageError(
                f"--lens {self.model} --distortion {coeffs}: the image corner sees "
                f"{half:.0f} deg off the axis, wider than the {MAX_SOURCE_HALF_ANGLE_DEG:g} "
                "deg the pinhole render it is drawn from covers: give a narrower --fovy or "
                "smaller coefficients")
        back = self.distort(rays)
        if not np.allclose(back, np.stack([xd, yd], axis=-1), atol=1e-9):
            raise UsageError(f"--distortion {coeffs}: the mapping cannot be inverted over "
                             f"the {height}x{width} image (its tangential terms fold it): "
                             "give smaller p1 p2")

    def source(self, K: np.ndarray, height: int, width: int, margin: float = 2.0,
               ) -> tuple[float, int, int]:
        """The pinhole render a distorted image is resampled from: (fovy degrees, height,
        width) of a centred pinhole of the same focal length whose pixels cover every ray of
        the distorted image with ``margin`` pixels to spare (the pinhole's own size where
        the lens is one)."""
        if self.is_pinhole:
            return 2 * math.degrees(math.atan((height / 2) / K[1, 1])), height, width
        rays = self.pixels_to_rays(_border(height, width, subpixel=True), K)
        half_w = float(np.abs(rays[:, 0]).max()) * K[0, 0] + margin
        half_h = float(np.abs(rays[:, 1]).max()) * K[1, 1] + margin
        w_src, h_src = int(math.ceil(2 * half_w + 1)), int(math.ceil(2 * half_h + 1))
        fovy = 2 * math.degrees(math.atan((h_src / 2) / K[1, 1]))
        return fovy, h_src, w_src


@functools.lru_cache(maxsize=8)
def _pixel_rays(lens: Lens, K: bytes, height: int, width: int) -> np.ndarray:
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    rays = lens.pixels_to_rays(np.stack([u, v], axis=-1), np.frombuffer(K).reshape(3, 3))
    rays.setflags(write=False)
    return rays


def _search_end(model: str) -> float:
    return np.pi / 2 if model == "fisheye" else _R_SEARCH


@functools.lru_cache(maxsize=64)
def _fold(model: str, distortion: tuple[float, ...]) -> float:
    lens = Lens(model, distortion)
    rho = np.linspace(0.0, _search_end(model), _FOLD_SAMPLES)
    _, slope = lens._radial(rho)
    down = np.flatnonzero(slope <= 0)
    return float(rho[down[0] - 1]) if len(down) else float(rho[-1])


def _border(height: int, width: int, subpixel: bool = False) -> np.ndarray:
    """(M, 2) pixel coordinates along the image's border (its outer pixel centres, or with
    ``subpixel`` the outer edges a supersampled resampling reaches)."""
    lo = -0.5 if subpixel else 0.0
    us = np.linspace(lo, width - 1 - lo, max(2, width))
    vs = np.linspace(lo, height - 1 - lo, max(2, height))
    return np.concatenate([np.stack([us, np.full_like(us, lo)], 1),
                           np.stack([us, np.full_like(us, height - 1 - lo)], 1),
                           np.stack([np.full_like(vs, lo), vs], 1),
                           np.stack([np.full_like(vs, width - 1 - lo), vs], 1)])


def lens_of(model: str, distortion: tuple[float, ...] | list[float] | None) -> Lens:
    """The lens of ``--lens`` and ``--distortion`` (None: no coefficients)."""
    return Lens(model, tuple(distortion or ()))


def read_lens(f) -> Lens:
    """The lens of an open shard (h5py.File): attr ``lens`` and dataset ``distortion`` (its
    first camera's row: every camera of a shard has the same lens); the pinhole where a shard
    has neither (every shard of schema version 1 or 2 rendered without ``--lens``)."""
    model = f.attrs.get("lens", "pinhole")
    if isinstance(model, bytes):
        model = model.decode()
    if model == "pinhole":
        return Lens()
    if "distortion" not in f:
        raise ValueError(f"{f.filename}: attr lens is {model!r} but the shard has no "
                         "distortion dataset: render it again")
    row = np.asarray(f["distortion"][0], np.float64)
    n = max(COEFFICIENTS[str(model)])
    return Lens(str(model), tuple(row[:n].tolist()))

