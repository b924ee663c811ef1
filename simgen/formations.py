"""Five-drone formations flying over the harbour: camera-to-world poses per frame.

A formation is a ring of N drones around a centre that flies a smooth closed path over the
yard at constant speed. The ring turns with the direction of travel, so the views sweep the
yard. Three formations, as in the paper's Industrial datasets:

- ``circle``: every camera yawed towards the ring centre and pitched down: a large shared view;
- ``rotation``: every camera yawed outwards, away from the centre: small overlap;
- ``pose``: varied relative poses: each drone has its own radius, altitude, yaw and pitch
  offsets that change smoothly along the path, and the mean altitude is higher.

Each drone is two mocap bodies added to the scene's spec: ``drone_i`` (a small visible
quadrotor, class ``drone``, kept level and yawed) and ``camera_i`` (the camera, on a gimbal
below the body, with the full orientation). :func:`trajectory` computes every pose without
MuJoCo; :func:`add_drones` and :func:`set_frame` place them in a model.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict, dataclass

import numpy as np

from simgen.core import portable
from simgen.core.errors import UsageError
from simgen.core.flags import (
    add_setting_arguments,
    check_bounds,
    command_flags,
    setting,
    values_from_args,
)
from simgen.core.limits import MAX_CAMERAS, MAX_FRAMES, MAX_IMAGE_SIDE, MAX_SEED, check_frame_pixels

FORMATIONS = ("circle", "rotation", "pose")

#: Per-formation defaults: ring radius (m), altitude above the yard (m), camera pitch below
#: the horizon (deg). 35 m clears the yard cranes (23 m) and floodlight masts (30 m); with
#: the default 90 deg fovy a 50 deg pitch puts the top image row 5 deg below the horizon.
FORMATION_DEFAULTS = {
    "circle": {"radius": 10.0, "altitude": 35.0, "pitch_deg": 50.0},
    "rotation": {"radius": 10.0, "altitude": 35.0, "pitch_deg": 50.0},
    "pose": {"radius": 12.0, "altitude": 45.0, "pitch_deg": 50.0},
}

#: ``pose`` formation: amplitudes of the per-drone offsets, which vary smoothly along the path.
POSE_RADIUS_JITTER = 4.0  # m
POSE_ALTITUDE_JITTER = 6.0  # m
POSE_YAW_JITTER_DEG = 35.0
POSE_PITCH_JITTER_DEG = 12.0

#: The camera hangs on a gimbal this far below the drone body, out of its own view.
GIMBAL_DROP = 0.35  # m
#: Independent random streams derived from the run's seed.
_PATH_STREAM, _POSE_STREAM = 101, 102


_GROUP = "formation and cameras"


@dataclass(frozen=True)
class FormationConfig:
    """How the drones fly and what their cameras are.

    Each field carries its flag (:func:`simgen.core.flags.setting`): ``simgen render`` and
    ``simgen overlap`` derive their formation flags from it, and a shard's recorded JSON its
    remake command.

    Args:
        formation: ``circle``, ``rotation`` or ``pose``.
        frames: total frames of the trajectory.
        cameras: number of drones (one camera each).
        height, width: image size in pixels.
        fovy_deg: vertical field of view (the paper: 90 deg).
        radius: ring radius in metres (None: the formation's default).
        altitude: height of the ring above the yard, metres (None: default).
        pitch_deg: camera pitch below the horizon, degrees (None: default).
        speed: speed of the ring centre along its path, m/s.
        fps: frames per second (time between frames is 1 / fps).
        seed: seed of the harbour layout, and of the path unless ``path_seed`` is set.
        path_seed: seed of the path's shape and of the ``pose`` offsets (None = ``seed``): a
            different path over the same harbour. Left out of :meth:`to_json` when None, so
            datasets made before it existed keep their settings and bytes.
        area: the stretch of the flight area along the quay (x) the ring centre flies over,
            as fractions (start, end) of its length (None: all of it): flights over separate
            stretches see separate ground (a held-out test area). Left out of
            :meth:`to_json` when None.
    """

    formation: str = setting(
        "circle", "circle: cameras face the ring centre (large overlap); rotation: they face "
        "outwards (small overlap); pose: varied per-drone radius, altitude, yaw and pitch, "
        "flown higher", group=_GROUP, choices=FORMATIONS)
    frames: int = setting(200, "frames in the trajectory", group=_GROUP, low=1, high=MAX_FRAMES)
    cameras: int = setting(5, "drones, one camera each", group=_GROUP, low=1, high=MAX_CAMERAS)
    height: int = setting(240, "image height, pixels", group=_GROUP, low=1, high=MAX_IMAGE_SIDE)
    width: int = setting(320, "image width, pixels", group=_GROUP, low=1, high=MAX_IMAGE_SIDE)
    fovy_deg: float = setting(90.0, "vertical field of view, degrees (the paper: 90)",
                              flag="--fovy", group=_GROUP, low=1.0, high=170.0)
    radius: float | None = setting(None, "ring radius, m (default: circle/rotation 10, pose 12)",
                                   group=_GROUP, type=float, low=0.0, high=500.0)
    altitude: float | None = setting(
        None, "ring altitude above the yard, m (default: circle/rotation 35, pose 45)",
        group=_GROUP, type=float, low=0.1, high=2000.0)
    pitch_deg: float | None = setting(None, "camera pitch below the horizon, degrees "
                                      "(default 50)", flag="--pitch", group=_GROUP, type=float,
                                      low=-90.0, high=90.0)
    speed: float = setting(3.0, "speed of the ring centre, m/s", group=_GROUP, low=0.0,
                           high=100.0)
    fps: float = setting(5.0, "frames per second of trajectory time", group=_GROUP, low=0.001,
                         high=1000.0)
    seed: int = setting(0, "seed of the scene layout and the path", group=_GROUP, low=0,
                        high=MAX_SEED)
    path_seed: int | None = setting(
        None, "seed of the path alone: another flight over the same harbour (default: --seed)",
        group=_GROUP, type=int, low=0, high=MAX_SEED)
    area: tuple[float, float] | None = setting(
        None, "the stretch of the flight area along the quay the ring centre flies over, as "
        "fractions START END of its length (default: all of it)", group=_GROUP, low=0.0,
        high=1.0, metavar=("START", "END"))

    def __post_init__(self) -> None:
        if self.formation not in FORMATIONS:
            raise UsageError(
                f"unknown formation {self.formation!r}; valid: {', '.join(FORMATIONS)}"
            )
        check_bounds(self)
        if self.area is not None:
            object.__setattr__(self, "area", tuple(float(v) for v in self.area))
            if len(self.area) != 2 or not self.area[0] < self.area[1]:
                raise UsageError(f"--area {self.area}: give START END with START < END")
        check_frame_pixels(self.cameras, self.height, self.width)
        # Unset geometry takes the formation's default; the resolved value is what is stored.
        for name, value in FORMATION_DEFAULTS[self.formation].items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)

    def to_json(self) -> dict:
        """All settings, defaults resolved (stored in every shard); ``path_seed`` only when
        set."""
        out = asdict(self)
        for name in ("path_seed", "area"):
            if out[name] is None:
                del out[name]
        if "area" in out:
            out["area"] = list(out["area"])
        return out

    @property
    def flight_seed(self) -> int:
        """The seed of the path and the ``pose`` offsets: ``path_seed``, else ``seed``."""
        return self.seed if self.path_seed is None else self.path_seed


# ---------------------------------------------------------------------------------------------
# The path of the ring centre


def _closed_path(
    config: FormationConfig, area: tuple[float, float, float, float], rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """The closed path of the ring centre: a Lissajous figure (1:2 frequencies, random phases
    and amplitudes) inside the flight area, sampled densely.

    Returns:
        curve (P, 2) metres, a closed polyline, and arclen (P,) metres from its start.
    """
    area = flown_area(config, area)
    # Keep the whole ring inside the area, not only its centre.
    reach = config.radius + (POSE_RADIUS_JITTER if config.formation == "pose" else 0.0)
    xmin, xmax, ymin, ymax = area
    if xmax - xmin > 2 * reach and ymax - ymin > 2 * reach:
        xmin, xmax, ymin, ymax = xmin + reach, xmax - reach, ymin + reach, ymax - reach
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    ax = (xmax - xmin) / 2 * rng.uniform(0.55, 0.9)
    ay = (ymax - ymin) / 2 * rng.uniform(0.55, 0.9)
    phase_x, phase_y = rng.uniform(0, 2 * np.pi, size=2)
    u = np.linspace(0.0, 2 * np.pi, 4097)
    curve = np.stack([cx + ax * np.sin(u + phase_x), cy + ay * np.sin(2 * u + phase_y)], axis=1)
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    return curve, np.concatenate([[0.0], np.cumsum(seg)])


def flown_area(config: FormationConfig,
               area: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """The part of the flight ``area`` (xmin, xmax, ymin, ymax) the ring centre flies over:
    the stretch ``config.area`` along x, or all of it."""
    if config.area is None:
        return area
    xmin, xmax, ymin, ymax = area
    start, end = config.area
    return (xmin + start * (xmax - xmin), xmin + end * (xmax - xmin), ymin, ymax)


def _path_rng(config: FormationConfig) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([config.flight_seed, _PATH_STREAM]))


def _centre_path(
    config: FormationConfig, area: tuple[float, float, float, float], rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Centre position and heading per frame on a closed, smooth, constant-speed path.

    The path (:func:`_closed_path`) is reparametrised by arc length so the centre moves at
    ``config.speed``.

    Returns:
        centres (F, 2) metres and headings (F,) radians.
    """
    curve, arclen = _closed_path(config, area, rng)

    def at(length: np.ndarray) -> np.ndarray:
        length = length % arclen[-1]
        return np.stack([np.interp(length, arclen, curve[:, k]) for k in (0, 1)], axis=1)

    s = np.arange(config.frames) / config.fps * config.speed  # (F,) distance travelled, m
    centres, nxt = at(s), at(s + 1.0)
    heading = portable.arctan2(nxt[:, 1] - centres[:, 1], nxt[:, 0] - centres[:, 0])
    return centres, heading


def centre_path(config: FormationConfig,
                area: tuple[float, float, float, float]) -> np.ndarray:
    """(F, 2) metres: the ring centre at every frame (the path :func:`trajectory` flies)."""
    return _centre_path(config, area, _path_rng(config))[0]


def loop_length(config: FormationConfig, area: tuple[float, float, float, float]) -> float:
    """Metres of the closed path the ring centre flies (one lap), for ``config``'s path seed.

    Args:
        config: the formation.
        area: (xmin, xmax, ymin, ymax), as for :func:`trajectory`.
    """
    return float(_closed_path(config, area, _path_rng(config))[1][-1])


def flight_distance(config: FormationConfig) -> float:
    """Metres the ring centre travels from the first frame to the last:
    ``(frames - 1) / fps * speed``."""
    return (config.frames - 1) / config.fps * config.speed


def wrap_warning(config: FormationConfig, area: tuple[float, float, float, float]) -> str | None:
    """Why a trajectory that flies past its own start (frames / fps * speed beyond one lap)
    makes a poor dataset, or None when it does not: its later frames revisit the ground of its
    first ones, so a split by shard would put test frames over training ground.

    Returns:
        One line naming the distance, the lap and the remedy; None for a trajectory that fits.
    """
    lap, flown = loop_length(config, area), flight_distance(config)
    if flown < lap:
        return None
    most = math.ceil(lap / config.speed * config.fps)  # (most - 1) / fps * speed < lap
    return (f"--frames {config.frames} at --speed {config.speed:g} m/s and --fps "
            f"{config.fps:g} fly {flown:.0f} m, past the {lap:.0f} m loop of this path: later "
            "frames revisit the first ones, so a split by shard puts test frames over training "
            f"ground; for split data use at most --frames {most} per flight and render more "
            "flights with other --path-seed values")


def _look_pose(position: np.ndarray, yaw: float, pitch: float) -> np.ndarray:
    """Camera-to-world pose (OpenCV axes, no roll) looking along ``yaw`` pitched down by ``pitch``.

    Args:
        position: (3,) camera centre, metres.
        yaw: heading of the optical axis in the world xy-plane, radians from +x.
        pitch: angle of the optical axis below the horizon, radians.
    """
    z = np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), -np.sin(pitch)])
    x = np.array([np.sin(yaw), -np.cos(yaw), 0.0])  # right of the view, horizontal
    y = np.cross(z, x)  # image down
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], axis=1)
    pose[:3, 3] = position
    return pose


def trajectory(
    config: FormationConfig, area: tuple[float, float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Camera poses of every drone at every frame.

    Args:
        config: the formation.
        area: (xmin, xmax, ymin, ymax) over which the ring centre flies (scene.flight_area).

    Returns:
        poses (F, N, 4, 4) float64 camera-to-world (OpenCV axes) and times (F,) float64 s.
    """
    centres, heading = _centre_path(config, area, _path_rng(config))
    n, frames = config.cameras, config.frames
    times = np.arange(frames) / config.fps
    ring = 2 * np.pi * np.arange(n) / n  # (N,) angle of each drone on the ring
    radius = np.full((frames, n), config.radius)
    altitude = np.full((frames, n), config.altitude)
    yaw_offset = np.zeros((frames, n))
    pitch = np.full((frames, n), np.deg2rad(config.pitch_deg))
    if config.formation == "pose":
        # Per-drone offsets: slow sinusoids with random frequency and phase, one per quantity.
        rng = np.random.default_rng(np.random.SeedSequence([config.flight_seed, _POSE_STREAM]))
        freq = rng.uniform(0.02, 0.08, size=(4, n))  # Hz
        phase = rng.uniform(0, 2 * np.pi, size=(4, n))
        wave = np.sin(2 * np.pi * freq[:, None, :] * times[None, :, None] + phase[:, None, :])
        radius = radius + POSE_RADIUS_JITTER * wave[0]
        altitude = altitude + POSE_ALTITUDE_JITTER * wave[1]
        yaw_offset = np.deg2rad(POSE_YAW_JITTER_DEG) * wave[2]
        pitch = pitch + np.deg2rad(POSE_PITCH_JITTER_DEG) * wave[3]
    angle = heading[:, None] + ring[None, :]  # (F, N) position of each drone on the ring
    xy = centres[:, None, :] + radius[..., None] * np.stack([np.cos(angle), np.sin(angle)], -1)
    inward = angle + np.pi
    yaw = (inward if config.formation in ("circle", "pose") else angle) + yaw_offset
    poses = np.empty((frames, n, 4, 4))
    for f in range(frames):
        for i in range(n):
            position = np.array([xy[f, i, 0], xy[f, i, 1], altitude[f, i]])
            poses[f, i] = _look_pose(position, yaw[f, i], pitch[f, i])
    return poses, times


# ---------------------------------------------------------------------------------------------
# Drones in the MuJoCo model


def add_drones(spec, config: FormationConfig) -> None:
    """Add ``drone_i`` and ``camera_i`` mocap bodies to a scene spec.

    The body is a small quadrotor (hub, two crossed arms, four rotor discs) with geoms named
    ``drone/<i>-<part>`` so the scene's class table maps them to ``drone``.

    Args:
        spec: the scene's ``mujoco.MjSpec`` (modified in place).
        config: the formation (cameras and fovy).
    """
    import mujoco

    dark = [0.12, 0.12, 0.14, 1.0]
    accent = [0.95, 0.45, 0.1, 1.0]
    for i in range(config.cameras):
        body = spec.worldbody.add_body(name=f"drone_{i}", mocap=True)
        body.add_geom(name=f"drone/{i}-hub", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[0.12, 0.12, 0.05], rgba=accent)
        for k, quat in enumerate(([0.9239, 0, 0, 0.3827], [0.3827, 0, 0, 0.9239])):
            body.add_geom(name=f"drone/{i}-arm{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=[0.32, 0.02, 0.015], quat=quat, rgba=dark)
        for k in range(4):
            a = np.pi / 4 + k * np.pi / 2
            body.add_geom(name=f"drone/{i}-rotor{k}", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                          size=[0.12, 0.005], pos=[0.3 * np.cos(a), 0.3 * np.sin(a), 0.03],
                          rgba=[0.3, 0.3, 0.32, 0.9])
        cam_body = spec.worldbody.add_body(name=f"camera_{i}", mocap=True)
        cam_body.add_camera(name=f"camera_{i}", fovy=config.fovy_deg)


def drone_bodies(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) positions and (N,) yaws of the drone bodies above cameras at ``pose`` (N, 4, 4):
    ``GIMBAL_DROP`` above each camera, level, yawed along its view."""
    forward = pose[:, :3, 2]
    return (pose[:, :3, 3] + [0.0, 0.0, GIMBAL_DROP],
            portable.arctan2(forward[:, 1], forward[:, 0]))


def drone_mocap_poses(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mocap positions/quaternions of bodies and cameras for one frame.

    The camera body's frame is the MuJoCo camera frame, ``R_mj = R_cv @ diag(1, -1, -1)``. The
    drone body sits ``GIMBAL_DROP`` above the camera, level, yawed along the view.

    Args:
        pose: (N, 4, 4) camera-to-world, OpenCV axes.

    Returns:
        body_pos (N, 3), body_quat (N, 4), cam_pos (N, 3), cam_quat (N, 4) (w, x, y, z).
    """
    import mujoco

    n = pose.shape[0]
    body_pos = pose[:, :3, 3] + [0.0, 0.0, GIMBAL_DROP]
    cam_pos = pose[:, :3, 3].copy()
    body_quat = np.empty((n, 4))
    cam_quat = np.empty((n, 4))
    for i in range(n):
        r_mj = pose[i, :3, :3] @ np.diag([1.0, -1.0, -1.0])
        mujoco.mju_mat2Quat(cam_quat[i], r_mj.reshape(-1))
        forward = pose[i, :3, 2]
        yaw = math.atan2(forward[1], forward[0])
        body_quat[i] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    return body_pos, body_quat, cam_pos, cam_quat


# ---------------------------------------------------------------------------------------------
# Command-line flags shared by render and overlap


def add_formation_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of :class:`FormationConfig` (``simgen render`` and ``simgen overlap``)."""
    add_setting_arguments(parser, FormationConfig)


def formation_config_from_args(args: argparse.Namespace) -> FormationConfig:
    """:class:`FormationConfig` from the flags of :func:`add_formation_arguments`."""
    return FormationConfig(**values_from_args(FormationConfig, args))


def formation_flags(settings: dict) -> list[str]:
    """``--formation circle --frames 200 ...``: every recorded formation setting as flags."""
    return command_flags(FormationConfig, settings)
