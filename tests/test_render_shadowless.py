"""Filament draws the harbour's flat land and sea into no shadow map (they can shadow nothing
the cameras see): the model marks them ``castshadow`` false, none rises above the land, the
renderer honours the mark, and the labels and the look stay as they were."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import simgen.render.filament as filament
from simgen.core.conventions import CLASS_INDEX
from simgen.formations import FormationConfig
from simgen.render import RenderPlan
from simgen.render.shard import FrameSource

H, W = 96, 128


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    src = FrameSource(RenderPlan(FormationConfig(frames=2, height=H, width=W), 2,
                                 tmp_path_factory.mktemp("unused")))
    src.close()  # each test opens its own renderers on the compiled model
    yield src


def shadowless_geoms(model) -> list[int]:
    """Geom ids the model keeps out of the shadow maps."""
    return np.flatnonzero(~model.geom_castshadow.astype(bool)).tolist()


def frame(source: FrameSource, shadowless=None) -> tuple[np.ndarray, ...]:
    """Render 0 of a fresh renderer (the same noise in each), ``shadowless`` geoms (None: the
    model's own) out of the shadow maps."""
    model = source.model
    if shadowless is not None:
        model = copy.copy(model)
        model.geom_castshadow[:] = True
        model.geom_castshadow[list(shadowless)] = False
    with filament.FilamentRenderer(model, H, W, source.geom_class) as renderer:
        source.set_frame(0)
        return renderer.render(source.data)


def test_the_shadowless_geoms_are_the_flat_land_and_sea(source):
    model = source.model
    ids = shadowless_geoms(model)
    names = {model.geom(g).name for g in ids}
    # The flat land and sea, and the skyline's far blocks (beyond 420 m, a mesh of their own
    # that casts no shadow: the shadow maps' cost stays with the near scene).
    assert names == {"water/water", "water/foam", "ground/apron", "ground/pavement",
                     "ground/hinterland", "road/road", "building/far"}
    assert "ground/quay_wall" not in names  # it casts the quay's shadow on the water
    source.set_frame(0)
    data = source.data
    # world z of every vertex of the flat ones: none rises above the land (the land's 0.5 m
    # skirts, which close its seams, hang below it), so none can shadow what stands on it
    for g in ids:
        if model.geom(g).name == "building/far":
            continue
        mesh = model.geom_dataid[g]
        start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        verts = model.mesh_vert[start:start + count]
        z = verts @ data.geom_xmat[g].reshape(3, 3)[2] + data.geom_xpos[g][2]
        assert z.max() < 0.05, (model.geom(g).name, z.max())
    # the whole sea is among them
    water = {g for g in range(model.ngeom) if source.geom_class[g] == CLASS_INDEX["water"]}
    assert water <= set(ids)


def test_labels_are_unchanged_and_the_look_barely_moves(source):
    rgb, depth, seg = frame(source)
    rgb0, depth0, seg0 = frame(source, shadowless=[])  # every geom casts, as before
    np.testing.assert_array_equal(depth, depth0)
    np.testing.assert_array_equal(seg, seg0)
    moved = np.abs(rgb.astype(int) - rgb0.astype(int)).max(axis=-1) > 8
    assert moved.mean() < 1e-3, f"{moved.mean():.2%} of pixels moved by more than 8 levels"


def test_the_renderer_honours_the_names(source):
    """Marking the containers takes their shadows off the yard: the mark is not a no-op."""
    containers = [g for g in range(source.model.ngeom)
                  if source.geom_class[g] == CLASS_INDEX["container"]]
    assert containers
    rgb = frame(source)[0].astype(int)
    unshadowed = frame(source, shadowless=shadowless_geoms(source.model)
                       + containers)[0].astype(int)
    brighter = (unshadowed - rgb).max(axis=-1) > 8
    assert brighter.mean() > 0.01, f"only {brighter.mean():.2%} of pixels lit up"


def test_a_dataset_begun_before_the_change_is_not_finished_with_other_bytes(tmp_path):
    """Its RGB bytes changed (0.2.0), so a Filament shard records ``look_revision`` in its
    ``render`` settings, and ``--resume`` refuses a shard without it instead of mixing; a
    classic one too since revision 6."""
    import h5py

    from simgen.core.errors import UsageError
    from simgen.core.shards import read_attrs, write_attrs
    from simgen.harbour.look import LOOK_REVISION
    from simgen.render import render_dataset

    plan = RenderPlan(FormationConfig(frames=2, height=24, width=32), 1, tmp_path / "d",
                      renderer="filament")
    render_dataset(plan, progress=False)
    shard = tmp_path / "d" / "shard-00000.h5"
    with h5py.File(shard, "r+") as f:
        settings = read_attrs(f)["render"]
        assert settings["look_revision"] == LOOK_REVISION
        del settings["look_revision"]  # what simgen 0.1.0 wrote
        write_attrs(f, {"render": settings})
    with pytest.raises(UsageError, match="shard-00000.h5 was made with other settings"):
        render_dataset(plan, resume=True, progress=False)
    with h5py.File(shard, "r") as f:  # and left it as it was
        assert "look_revision" not in read_attrs(f)["render"]
    # classic shards record it since revision 6 (the land's seams moved its depth by mm)
    classic = RenderPlan(FormationConfig(frames=2, height=24, width=32), 1, tmp_path / "c",
                         renderer="classic")
    render_dataset(classic, progress=False)
    with h5py.File(tmp_path / "c" / "shard-00000.h5", "r+") as f:
        settings = read_attrs(f)["render"]
        assert settings["look_revision"] == LOOK_REVISION
        del settings["look_revision"]  # what simgen wrote before revision 6
        write_attrs(f, {"render": settings})
    with pytest.raises(UsageError, match="shard-00000.h5 was made with other settings"):
        render_dataset(classic, resume=True, progress=False)
