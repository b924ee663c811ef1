"""Draw cost of the harbour scene: ms per RGB (with shadows) and per segmentation pass.

Compiles :func:`simgen.build_spec`, adds a camera 25 m above the yard pitched down
45 degrees, and times ``mujoco.Renderer`` passes at 240x320; the same for a plain scene
(ground plane + 30 boxes) to show the fixed cost of a pass. Prints one JSON object last.

    python bench/scene_draw.py [--seed 0] [--repeats 40]
"""

from __future__ import annotations

import argparse
import json
import time

from simgen.render.backend import select_gl_backend  # noqa: E402

select_gl_backend()  # before anything imports mujoco

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from simgen.harbour import SceneConfig, flight_area, sun_direction, sun_position  # noqa: E402
from simgen.harbour import config as harbour  # noqa: E402
from simgen.harbour.build import build_spec  # noqa: E402


def _camera(spec: mujoco.MjSpec, pos: list[float], yaw_deg: float, pitch_deg: float) -> None:
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    fwd = np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), -np.sin(pitch)])
    right = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    up = np.cross(right, fwd)
    spec.worldbody.add_camera(name="bench", pos=pos, xyaxes=[*right, *up], fovy=90.0)


def _plain_spec(config: SceneConfig) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.stat.extent = harbour.EXTENT
    spec.visual.map.znear = harbour.ZNEAR / harbour.EXTENT
    spec.visual.map.zfar = harbour.ZFAR / harbour.EXTENT
    spec.visual.map.shadowclip = harbour.SHADOW_HALF_WIDTH / harbour.EXTENT
    spec.visual.quality.shadowsize = config.shadow_size
    sun = spec.worldbody.add_body(name="sun", mocap=True, pos=[0, 0, 100])
    sun.add_light(type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                  dir=sun_direction(config).tolist(), castshadow=True)
    spec.worldbody.add_geom(name="ground/plane", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            size=[500, 500, 1])
    rng = np.random.default_rng(0)
    for i in range(30):
        spec.worldbody.add_geom(name=f"container/{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                size=[3, 1.2, 1.3], pos=[*rng.uniform(-40, 40, 2), 1.3],
                                rgba=[*rng.uniform(0, 1, 3), 1])
    return spec


def time_passes(spec: mujoco.MjSpec, config: SceneConfig, repeats: int,
                height: int = 240, width: int = 320) -> dict:
    """Compile ``spec`` with the bench camera and time RGB and segmentation passes (ms)."""
    xmin, xmax, ymin, ymax = flight_area(config)
    centre = [(xmin + xmax) / 2, (ymin + ymax) / 2]
    _camera(spec, [centre[0], centre[1] - 25.0, 25.0], 90.0, 45.0)
    model = spec.compile()
    data = mujoco.MjData(model)
    sun = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "sun")
    data.mocap_pos[model.body_mocapid[sun]] = sun_position(config, [*centre, 0.0])
    mujoco.mj_forward(model, data)
    out = {"ngeom": int(model.ngeom), "nmeshvert": int(model.nmeshvert),
           "nmeshface": int(model.nmeshface)}
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = True
        for mode in ("rgb", "seg"):
            if mode == "seg":
                renderer.enable_segmentation_rendering()
            renderer.update_scene(data, "bench")
            renderer.render()  # warm-up: uploads, shader compilation
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                renderer.update_scene(data, "bench")
                renderer.render()
                times.append(time.perf_counter() - start)
            # the median, and the minimum (the least disturbed by other processes)
            out[f"{mode}_ms"] = round(float(np.median(times)) * 1000, 2)
            out[f"{mode}_min_ms"] = round(float(np.min(times)) * 1000, 2)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=40)
    args = parser.parse_args()
    config = SceneConfig(seed=args.seed)
    start = time.perf_counter()
    spec = build_spec(config)
    build_s = time.perf_counter() - start
    harbour = time_passes(spec, config, args.repeats)
    plain = time_passes(_plain_spec(config), config, args.repeats)
    result = {"build_spec_s": round(build_s, 2), "harbour": harbour, "plain_boxes": plain,
              "shadow_size": config.shadow_size, "size": [240, 320]}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
