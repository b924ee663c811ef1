"""The harbour as one MuJoCo model: textures, merged meshes per class, lights, sky and fog.

:func:`build_spec` assembles an :class:`mujoco.MjSpec` from the layout, the materials and
the geometry; :func:`geom_classes` is the geom -> class table segmentation uses (every geom
is named ``"<class>/<part>"``); :func:`write_mjcf` writes the scene for MuJoCo's viewer.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import mujoco
import numpy as np

from simgen.core.conventions import CLASS_INDEX, CLASS_NAMES
from simgen.harbour.config import (
    EXTENT,
    FOG_END,
    FOG_RGB,
    FOG_START,
    SHADOW_HALF_WIDTH,
    SKY_AMBIENT,
    SKY_DIFFUSE,
    SKY_FILL_DIR,
    SKY_HORIZON,
    SKY_TOP,
    SUN_DIFFUSE,
    ZFAR,
    ZNEAR,
    SceneConfig,
    palettes,
)
from simgen.harbour.geometry import (
    FLAT_GROUND,
    add_building,
    add_car,
    add_clutter,
    add_rtg,
    add_ship,
    add_stacks,
    add_sts,
    add_truck,
    foam_mesh,
    ground_meshes,
)
from simgen.harbour.hinterland import add_city_tiles, add_wagon, casts_shadow
from simgen.harbour.layout import flight_area, plan_layout, stream, sun_direction, sun_position
from simgen.harbour.look import LookConfig, apply_lighting, apply_materials
from simgen.harbour.materials import (
    ATLAS_MATERIALS,
    GROUND_MATERIALS,
    GROUND_TEXTURES,
    MaterialParams,
    class_atlases,
    container_strip,
)
from simgen.harbour.mesh import MeshBuilder
from simgen.harbour.textures import add_texture, foam_texture, png, texture_image


def _add_textured(spec: mujoco.MjSpec, name: str, image: np.ndarray,
                  params: MaterialParams) -> str:
    """Register ``image`` as texture + material ``name``, with the classic renderer's Phong
    and Filament's metallic/roughness parameters."""
    add_texture(spec, name, image)
    mat = spec.add_material(name=name, specular=params.specular, shininess=params.shininess,
                            rgba=[1, 1, 1, 1])
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = name
    return name


def _add_mesh_geom(spec: mujoco.MjSpec, mb: MeshBuilder, cls: str, part: str,
                   material: str, castshadow: bool = True) -> None:
    """One merged, static, collision-free mesh geom named ``"<cls>/<part>"``; ``castshadow``
    False keeps it out of the shadow maps (it still receives shadows)."""
    if cls not in CLASS_INDEX:
        raise ValueError(f"unknown class {cls!r}; valid: {', '.join(CLASS_NAMES)}")
    verts, normals, uvs, faces = mb.arrays()
    mesh = spec.add_mesh(name=f"{cls}_{part}")
    mesh.uservert = verts.astype(np.float32).ravel().tolist()
    mesh.usernormal = normals.astype(np.float32).ravel().tolist()
    mesh.usertexcoord = uvs.astype(np.float32).ravel().tolist()
    mesh.userface = faces.ravel().tolist()
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # flat parts have no volume
    spec.worldbody.add_geom(name=f"{cls}/{part}", type=mujoco.mjtGeom.mjGEOM_MESH,
                            meshname=mesh.name, material=material, contype=0, conaffinity=0,
                            castshadow=castshadow)


def _setup_visual(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    """Near/far planes, shadow box, fog and haze, dim headlight, gradient sky."""
    xmin, xmax, ymin, ymax = flight_area(config)
    spec.stat.extent = EXTENT
    spec.stat.center = [(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0]
    vis = spec.visual
    vis.map.znear = ZNEAR / EXTENT
    vis.map.zfar = ZFAR / EXTENT
    vis.map.shadowclip = SHADOW_HALF_WIDTH / EXTENT
    vis.map.fogstart = FOG_START / EXTENT
    vis.map.fogend = FOG_END / EXTENT
    vis.map.haze = 0.35
    vis.quality.shadowsize = config.shadow_size
    vis.rgba.fog = [*FOG_RGB, 1.0]
    vis.rgba.haze = [*SKY_HORIZON, 1.0]
    vis.headlight.ambient = [0.06, 0.06, 0.06]
    vis.headlight.diffuse = [0.10, 0.10, 0.10]
    vis.headlight.specular = [0.0, 0.0, 0.0]
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=list(SKY_TOP),
                     rgb2=list(SKY_HORIZON), width=256, height=256)
    centre = [(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0]
    sun = spec.worldbody.add_body(name="sun", mocap=True,
                                  pos=sun_position(config, centre).tolist())
    sun.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                  dir=sun_direction(config).tolist(), castshadow=True,
                  diffuse=list(SUN_DIFFUSE), ambient=[0.0, 0.0, 0.0], specular=[0.35, 0.35, 0.33])
    # MuJoCo draws a shadow-casting light in an additive pass that the shadow blocks entirely
    # (ambient included), so the skylight that fills shadows is a second, shadowless light.
    spec.worldbody.add_light(name="sky", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                             dir=list(SKY_FILL_DIR), castshadow=False, diffuse=list(SKY_DIFFUSE),
                             ambient=list(SKY_AMBIENT), specular=[0.0, 0.0, 0.0])


def build_spec(config: SceneConfig, look: LookConfig | None = None,
               reuse: bool = False) -> mujoco.MjSpec:
    """The static harbour of ``config`` as an MjSpec (same seed -> identical spec).

    The spec holds: a mocap body "sun" with the one shadow-casting directional light, a dim
    headlight, a gradient skybox, fog and haze, and one merged mesh geom per (class, texture)
    named ``"<class>/<part>"`` (see :func:`geom_classes`). Textures are PNG bytes in
    the textures (their pixels given directly, see :func:`simgen.harbour.textures.add_texture`).

    Args:
        config: the layout parameters and seed.
        look: the physically based look for the Filament renderer (materials, photometric
            lights, sky light, fog, exposure; :mod:`simgen.harbour.look`); None: the scene as
            the classic renderer draws it.
        reuse: keep what neither the sun nor the look's lighting changes (the layout, the
            meshes, every texture and material map: most of the cost) for the next call in
            this process, which then copies it and only lights it: the per-shard sun and look
            of ``--randomize``. The spec is the one built without it.

    Returns:
        An uncompiled :class:`mujoco.MjSpec`; the caller adds drones and cameras and compiles.
    """
    unlit = dataclasses.replace(config, sun_elevation_deg=SUN_PLACEHOLDER[0],
                                sun_azimuth_deg=SUN_PLACEHOLDER[1])
    shift = 0 if look is None else look.palette_shift
    spec = _unlit_cached(unlit, look is not None, shift).copy() if reuse \
        else _unlit(unlit, look is not None, shift)
    _place_sun(spec, config)
    if look is not None:
        apply_lighting(spec, look, config)
    return spec


#: The sun of the unlit harbour, which :func:`_place_sun` moves: every part of the build but
#: the sun's body and light is independent of it.
SUN_PLACEHOLDER = (50.0, 225.0)


def _place_sun(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    """Point the sun of ``spec`` (body and light) as ``config`` says."""
    xmin, xmax, ymin, ymax = flight_area(config)
    centre = [(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0]
    spec.body("sun").pos = sun_position(config, centre).tolist()
    spec.light("sun").dir = sun_direction(config).tolist()


def _unlit(config: SceneConfig, physically_based: bool, palette_shift: int) -> mujoco.MjSpec:
    """Everything of :func:`build_spec` but the sun's direction and the look's lighting."""
    look = LookConfig(palette_shift=palette_shift) if physically_based else None
    lay = plan_layout(config)
    spec = mujoco.MjSpec()
    spec.modelname = "harbour"
    spec.compiler.degree = False
    _setup_visual(spec, config)
    tex_rng = stream(config, "textures")
    water_rng = stream(config, "water")  # the water and its foam: their own stream

    # ---- ground, water, roads: repeating textures. With the physically based look the flat
    # land and the sea (and the foam on it), which can shadow nothing, stay out of Filament's
    # shadow maps, most of what they rasterized (see simgen.render.filament); the classic
    # scene keeps its shadows as they were.
    flat_casts = look is None
    for name, mb in ground_meshes(lay).items():
        params = GROUND_MATERIALS[name]
        rng = water_rng if name == "water" else tex_rng
        material = _add_textured(spec, name, GROUND_TEXTURES[name](rng), params)
        _add_mesh_geom(spec, mb, params.cls, name, material,
                       castshadow=flat_casts or name not in FLAT_GROUND)
    foam = foam_mesh(lay)  # on the water along the quay wall and the hulls: class water
    material = _add_textured(spec, "water_foam", foam_texture(water_rng),
                             GROUND_MATERIALS["water"])
    _add_mesh_geom(spec, foam, GROUND_MATERIALS["water"].cls, "foam", material,
                   castshadow=flat_casts)

    # ---- everything else: one atlas and one merged mesh per class
    atlases = class_atlases(tex_rng)
    add_city_tiles(atlases["building"], stream(config, "citytex"))  # the city past the fence
    images = {name: atlas.pack() for name, atlas in atlases.items()}
    builders = {name: MeshBuilder() for name in atlases}
    tiles = {name: atlas.tiles for name, atlas in atlases.items()}
    containers = MeshBuilder()
    add_stacks(containers, lay.containers)
    if not containers.empty:
        material = _add_textured(spec, "container_atlas",
                                 container_strip(tex_rng, _strip(lay.strip, look)),
                                 ATLAS_MATERIALS["container"])
        _add_mesh_geom(spec, containers, "container", "stacks", material)
    for crane in lay.sts:
        add_sts(builders["crane"], crane, tiles["crane"])
    for rtg in lay.rtgs:
        add_rtg(builders["crane"], rtg, tiles["crane"])
    for ship in lay.ships:
        add_ship(builders["ship"], ship, tiles["ship"])
    far = MeshBuilder()  # buildings far out: out of the shadow maps
    for b in lay.buildings:
        add_building(builders["building"] if casts_shadow(config, b) else far, b,
                     tiles["building"])
    for t in lay.trucks:
        add_truck(builders["vehicle"], t, tiles["vehicle"])
    for car in lay.cars:
        add_car(builders["vehicle"], car, tiles["vehicle"])
    for wagon in lay.wagons:
        add_wagon(builders["vehicle"], wagon, tiles["vehicle"])
    add_clutter(builders["clutter"], lay, tiles["clutter"])
    for name, mb in builders.items():
        if mb.empty and not (name == "building" and not far.empty):
            continue
        params = ATLAS_MATERIALS[name]
        material = _add_textured(spec, f"{name}_atlas", images[name], params)
        if not mb.empty:
            _add_mesh_geom(spec, mb, params.cls, name, material)
    if not far.empty:
        _add_mesh_geom(spec, far, "building", "far", "building_atlas", castshadow=False)
    if physically_based:
        apply_materials(spec, config)
    return spec


_unlit_cached = functools.lru_cache(maxsize=1)(_unlit)


def _strip(strip: np.ndarray, look: LookConfig | None) -> np.ndarray:
    """The container colour strip, its palette indices shifted by the look's palette shift."""
    if look is None or look.palette_shift == 0:
        return strip
    return (strip + look.palette_shift) % len(palettes()["container"])


def geom_classes(model: mujoco.MjModel) -> np.ndarray:
    """Semantic class of every geom, from its name ``"<classname>/<anything>"``.

    Args:
        model: a compiled model whose geoms are all named that way (the harbour's merged
            meshes, the drones' ``"drone/<i>..."`` parts).

    Returns:
        (model.ngeom,) uint8 index into :data:`simgen.core.conventions.CLASS_NAMES`.

    Raises:
        ValueError: a geom without a name, or whose prefix is not a class; the message names
            the geom and the valid classes.
    """
    out = np.zeros(model.ngeom, np.uint8)
    for i in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i)
        prefix = (name or "").split("/", 1)[0]
        if not name or "/" not in name or prefix not in CLASS_INDEX:
            shown = repr(name) if name else "(unnamed)"
            raise ValueError(f"geom {i} {shown} has no class prefix; name it '<class>/...' "
                             f"with class one of: {', '.join(CLASS_NAMES)}")
        out[i] = CLASS_INDEX[prefix]
    return out


def write_mjcf(spec: mujoco.MjSpec, out: Path) -> list[Path]:
    """Write ``spec`` as ``out`` (MJCF) plus its textures under ``<stem>_textures/``.

    Returns:
        The paths written, XML first.
    """
    tex_dir = f"{out.stem}_textures"
    assets = dict(spec.assets)
    renamed: dict[str, bytes] = {}
    for tex in spec.textures:
        if len(tex.data):  # pixels given directly (add_texture): written out as a PNG
            tex.file = f"{tex_dir}/{tex.name}.png"
            renamed[tex.file] = png(texture_image(tex))
            tex.data = b""
        elif tex.file:  # a PNG asset already
            renamed[f"{tex_dir}/{tex.file}"] = assets[tex.file]
            tex.file = f"{tex_dir}/{tex.file}"
    spec.assets = renamed
    (out.parent / tex_dir).mkdir(parents=True, exist_ok=True)
    written = [out]
    out.write_text(spec.to_xml())
    for file, data in renamed.items():
        path = out.parent / file
        path.write_bytes(data)
        written.append(path)
    return written
