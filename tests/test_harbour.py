"""Tests of simgen.harbour: the seeded harbour compiles, is labelled, deterministic and sane."""

from __future__ import annotations

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from simgen import cli  # noqa: E402
from simgen.core.conventions import CLASS_INDEX  # noqa: E402
from simgen.harbour import (  # noqa: E402
    SceneConfig,
    SceneConfigError,
    container_boxes,
    flight_area,
    plan_layout,
    sun_direction,
    sun_position,
)
from simgen.harbour.build import build_spec, geom_classes  # noqa: E402
from simgen.harbour.layout import SHIP_HATCH_TOP, TRAILER_DECK  # noqa: E402

REQUIRED = ("water", "ground", "road", "container", "building", "crane", "ship", "vehicle",
            "clutter")


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return build_spec(SceneConfig(seed=0)).compile()


@pytest.mark.parametrize("seed", [1, 7])
def test_compiles_for_several_seeds(seed: int) -> None:
    config = SceneConfig(seed=seed, block_rows=3, ships=1, trucks=6)
    m = build_spec(config).compile()
    classes = geom_classes(m)
    assert classes.shape == (m.ngeom,)
    assert m.ngeom <= 60


def test_geom_classes_cover_every_geom_and_all_classes(model: mujoco.MjModel) -> None:
    classes = geom_classes(model)
    assert classes.dtype == np.uint8 and classes.shape == (model.ngeom,)
    present = set(classes.tolist())
    for name in REQUIRED:
        assert CLASS_INDEX[name] in present, name
    assert CLASS_INDEX["sky"] not in present


def test_geom_classes_accepts_drones_and_names_a_bad_geom() -> None:
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(name="drone/0/body", size=[0.1, 0, 0])
    spec.worldbody.add_geom(name="ground/x", size=[0.1, 0, 0])
    assert geom_classes(spec.compile()).tolist() == [CLASS_INDEX["drone"],
                                                           CLASS_INDEX["ground"]]
    spec.worldbody.add_geom(name="lamppost/3", size=[0.1, 0, 0])
    with pytest.raises(ValueError, match=r"geom 2 'lamppost/3'.*one of: sky, water"):
        geom_classes(spec.compile())
    unnamed = mujoco.MjSpec()
    unnamed.worldbody.add_geom(size=[0.1, 0, 0])
    with pytest.raises(ValueError, match=r"geom 0 \(unnamed\)"):
        geom_classes(unnamed.compile())


def test_same_seed_identical_different_seed_differs(model: mujoco.MjModel) -> None:
    again = build_spec(SceneConfig(seed=0)).compile()
    other = build_spec(SceneConfig(seed=1)).compile()
    assert np.array_equal(model.mesh_vert, again.mesh_vert)
    assert np.array_equal(model.mesh_texcoord, again.mesh_texcoord)
    assert np.array_equal(model.tex_data, again.tex_data)
    assert model.mesh_vert.shape != other.mesh_vert.shape or not np.array_equal(
        model.mesh_vert, other.mesh_vert)
    assert not np.array_equal(model.tex_data, other.tex_data)


def test_layout_is_deterministic() -> None:
    a = container_boxes(SceneConfig(seed=5))
    b = container_boxes(SceneConfig(seed=5))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, container_boxes(SceneConfig(seed=6)))


@pytest.mark.parametrize("seed", [0, 3])
def test_containers_have_real_sizes_and_never_overlap(seed: int) -> None:
    boxes = container_boxes(SceneConfig(seed=seed))
    assert len(boxes) > 200
    size = boxes[:, 3:] - boxes[:, :3]
    length = size[:, :2].max(1)
    assert np.all(np.isclose(length, 6.058) | np.isclose(length, 12.192))
    assert np.allclose(size[:, :2].min(1), 2.438)
    assert np.all(np.isclose(size[:, 2], 2.591) | np.isclose(size[:, 2], 2.896))  # high cube
    # strict interior overlap of any two boxes (touching faces of a stack are allowed),
    # swept along x
    order = np.argsort(boxes[:, 0])
    for i in range(len(boxes)):
        a = boxes[order[i]]
        rest = boxes[order[i + 1:]]
        rest = rest[rest[:, 0] < a[3] - 1e-6]
        inter = np.minimum(a[3:], rest[:, 3:]) - np.maximum(a[:3], rest[:, :3])
        assert not np.all(inter > 1e-6, axis=1).any()
    # every container rests on the ground, a trailer, a hatch cover or another container
    tops = set(np.round(boxes[:, 5], 4).tolist())
    floors = {0.0, round(TRAILER_DECK, 4), round(SHIP_HATCH_TOP, 4)}
    assert all(round(z, 4) in floors or round(z, 4) in tops for z in boxes[:, 2])


def test_flight_area_lies_over_the_yard() -> None:
    config = SceneConfig()
    xmin, xmax, ymin, ymax = flight_area(config)
    assert -config.yard_length / 2 < xmin < xmax < config.yard_length / 2
    assert 0.0 < ymin < ymax
    layout = plan_layout(config)
    assert ymax <= layout.yard_end


def test_visual_settings(model: mujoco.MjModel) -> None:
    extent = model.stat.extent
    assert model.vis.map.znear * extent == pytest.approx(0.05, rel=1e-3)
    assert model.vis.map.zfar * extent >= 800.0
    assert model.vis.map.shadowclip * extent == pytest.approx(120.0, rel=1e-3)
    assert model.vis.map.fogend * extent <= model.vis.map.zfar * extent
    sun = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "sun")
    assert model.body_mocapid[sun] >= 0
    shadow = model.light_castshadow.astype(bool)
    assert shadow.sum() == 1 and model.light_bodyid[shadow][0] == sun
    assert model.light_type[shadow][0] == mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    assert any(model.tex_type == mujoco.mjtTexture.mjTEXTURE_SKYBOX)


def test_sun_position_centres_the_shadow_box() -> None:
    config = SceneConfig(sun_elevation_deg=40.0)
    target = np.array([10.0, 90.0, 0.0])
    pos = sun_position(config, target)
    d = sun_direction(config)
    assert np.isclose(np.linalg.norm(d), 1.0) and d[2] < 0
    t = -pos[2] / d[2]  # the light's axis meets the ground at the target
    assert np.allclose(pos + t * d, target)
    assert np.degrees(np.arcsin(-d[2])) == pytest.approx(40.0)


@pytest.mark.parametrize("kwargs, pattern", [
    ({"block_rows": 0}, r"^--block-rows 0: must be an integer in 1\.\.8$"),
    ({"block_rows": 2.0}, r"^--block-rows 2\.0: must be an integer in 1\.\.8$"),
    ({"fill": 1.5}, r"^--fill 1\.5: must be a finite number in 0\.\.1$"),
    ({"seed": -1}, r"^--seed -1: must be an integer in 0\.\.4294967295$"),
    ({"shadow_size": 1000}, r"^--shadow-size 1000: must be 512, 1024, 2048 or 4096$"),
    ({"block_columns": 12}, r"^--block-columns 12: must be at most \d+ for --yard-length 360"),
    ({"ships": 3}, r"^--ships 3: must be in 0\.\.2 \(160 m of quay per ship\)$"),
])
def test_config_rejects_bad_values(kwargs: dict, pattern: str) -> None:
    with pytest.raises(SceneConfigError, match=pattern):
        SceneConfig(**kwargs)
    assert issubclass(SceneConfigError, ValueError)


def test_config_to_json_round_trip() -> None:
    config = SceneConfig(seed=4, ships=1)
    assert SceneConfig(**config.to_json()) == config


def test_cli_writes_a_loadable_scene_and_refuses_to_overwrite(tmp_path, capsys) -> None:
    out = tmp_path / "harbour.xml"
    args = ["scene", "--seed", "2", "--out", str(out), "--block-rows", "2", "--trucks", "4"]
    assert cli.main(args) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.ngeom > 10 and m.ntex > 5
    assert (tmp_path / "harbour_textures").is_dir()
    before = out.read_bytes()
    assert cli.main(args) == 2
    assert "already holds a file; add --force" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert cli.main(args + ["--force"]) == 0
    assert cli.main(["scene", "--out", str(tmp_path / "x.xml"), "--fill", "2"]) == 2
    assert not (tmp_path / "x.xml").exists()


def _mjb(model: mujoco.MjModel) -> bytes:
    buffer = np.zeros(mujoco.mj_sizeModel(model), np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


@pytest.mark.slow
def test_a_harbour_lit_from_the_kept_unlit_one_is_the_harbour_built_whole() -> None:
    """--randomize builds each shard's sun and look on the unlit harbour the last shard kept:
    the model must be the one a whole build gives, to the byte, and a shard must leave
    nothing of its own lighting in what the next one copies."""
    import dataclasses

    from simgen.harbour import build
    from simgen.harbour.look import LookConfig, randomized

    scene = SceneConfig(seed=3, block_rows=2, ships=1, trucks=4)
    rng = np.random.default_rng(0)
    shards = [randomized(scene, LookConfig(), rng) for _ in range(2)]
    build._unlit_cached.cache_clear()
    try:
        reused = [_mjb(build_spec(s, look, reuse=True).compile()) for s, look in shards]
        assert build._unlit_cached.cache_info().hits == 1  # the second shard copied the first's
    finally:
        build._unlit_cached.cache_clear()
    whole = [_mjb(build_spec(s, look).compile()) for s, look in shards]
    assert reused == whole and whole[0] != whole[1]
    # the default sun, the classic scene: no placeholder left behind
    classic = dataclasses.replace(scene, sun_elevation_deg=35.0, sun_azimuth_deg=100.0)
    m = build_spec(classic).compile()
    assert np.allclose(m.light_dir[m.light("sun").id], sun_direction(classic))
