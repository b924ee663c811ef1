"""The compiled-harbour cache (simgen.render.model_cache): a harbour read back renders the same
bytes as the one built, its key moves with everything the build reads, and a damaged,
unwritable or switched-off cache never breaks a render."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

from simgen.core.shards import read_dataset_json
from simgen.formations import FormationConfig
from simgen.harbour.config import SceneConfig
from simgen.render import RenderPlan, build_model, model_cache, render_dataset, shard

XML = "<mujoco><worldbody><geom size='{}'/></worldbody></mujoco>"


def tiny_model(size: float = 1.0):
    return mujoco.MjModel.from_xml_string(XML.format(size))


def mjb(model) -> bytes:
    buffer = np.zeros(mujoco.mj_sizeModel(model), np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv(model_cache.CACHE_ENV, str(tmp_path / "cache"))
    return tmp_path / "cache" / "models"


def test_a_stored_model_reads_back_the_same(cache):
    model = tiny_model()
    assert model_cache.store("k", model)
    assert sorted(p.name for p in cache.iterdir()) == ["k.json", "k.mjb"]
    assert mjb(model_cache.load("k")) == mjb(model)
    assert model_cache.load("other") is None


def test_a_damaged_entry_is_deleted_and_not_read(cache):
    model_cache.store("k", tiny_model())
    data = bytearray((cache / "k.mjb").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (cache / "k.mjb").write_bytes(bytes(data))
    assert model_cache.load("k") is None
    assert not (cache / "k.mjb").exists() and not (cache / "k.json").exists()
    model_cache.store("k", tiny_model())
    (cache / "k.json").unlink()  # an .mjb without its record is never read
    assert model_cache.load("k") is None


def test_a_record_of_another_key_or_size_is_not_trusted(cache):
    # A forged entry: another model under k's name, with a record whose checksum matches it
    # but that was written for another key.
    model_cache.store("other", tiny_model())
    (cache / "other.mjb").rename(cache / "k.mjb")
    (cache / "other.json").rename(cache / "k.json")
    assert model_cache.load("k") is None
    assert not (cache / "k.mjb").exists()  # deleted: the next render rebuilds it
    # A record that is no record: a stream without end is read only up to the bound.
    model_cache.store("k", tiny_model())
    (cache / "k.json").write_bytes(b" " * (model_cache.MAX_RECORD_BYTES + 10) + b"{}")
    assert model_cache.load("k") is None
    model_cache.store("k", tiny_model())
    (cache / "k.json").unlink()
    (cache / "k.json").symlink_to("/dev/zero")
    assert model_cache.load("k") is None
    # The right record for a file of another size.
    model_cache.store("k", tiny_model())
    with open(cache / "k.mjb", "ab") as f:
        f.write(b"\0")
    assert model_cache.load("k") is None


def test_the_cache_keeps_its_newest_entries(cache):
    for i in range(model_cache.MAX_ENTRIES + 3):
        model_cache.store(f"k{i}", tiny_model())
        os.utime(cache / f"k{i}.mjb", (1000 + i, 1000 + i))  # in order, whatever the clock
    model_cache._evict(cache)
    kept = sorted(int(p.stem[1:]) for p in cache.glob("*.mjb"))
    assert kept == list(range(3, model_cache.MAX_ENTRIES + 3))
    assert len(list(cache.glob("*.json"))) == model_cache.MAX_ENTRIES


def test_off_and_unwritable_caches_are_skipped(tmp_path, monkeypatch):
    monkeypatch.setenv(model_cache.CACHE_ENV, "off")
    assert model_cache.cache_dir() is None
    assert not model_cache.store("k", tiny_model()) and model_cache.load("k") is None
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv(model_cache.CACHE_ENV, str(blocker))
    assert not model_cache.store("k", tiny_model()) and model_cache.load("k") is None


def test_a_process_whose_build_sources_changed_neither_reads_nor_writes(cache, monkeypatch):
    """Its code may be older than the files the key hashes: an entry it wrote would hold
    another build under the key of the new sources."""
    assert model_cache.store("k", tiny_model())
    import time

    assert time.time() - 3600 * 24 * 30 < model_cache._process_start() <= time.time()
    assert not model_cache.sources_changed()  # nothing edited since this process started
    monkeypatch.setattr(model_cache, "_process_start", lambda: 0.0)  # every file is newer
    assert model_cache.sources_changed()
    assert model_cache.load("k") is None
    assert not model_cache.store("k2", tiny_model())
    assert not (cache / "k2.mjb").exists()


def test_the_default_place_follows_xdg(tmp_path, monkeypatch):
    monkeypatch.delenv(model_cache.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert model_cache.cache_dir() == tmp_path / "simgen" / "models"


def test_the_key_moves_with_what_the_build_reads(tmp_path, monkeypatch):
    scene, drones = SceneConfig(), FormationConfig(cameras=5, height=60, width=80)
    key = shard.model_key(scene, None, drones)
    assert key == shard.model_key(SceneConfig(), None, FormationConfig(cameras=5, height=60,
                                                                       width=80))
    assert key != shard.model_key(SceneConfig(seed=1), None, drones)
    assert key != shard.model_key(scene, None, FormationConfig(cameras=5, height=60, width=81))
    from simgen.harbour.look import LookConfig

    assert key != shard.model_key(scene, LookConfig(), drones)
    # The build's source is part of it: an edited texture never reads an old harbour.
    package = Path(model_cache.__file__).resolve().parents[1]
    model_cache.source_hash.cache_clear()  # the sources as they are now
    real = model_cache.source_hash()
    copy = tmp_path / "simgen"
    for name in model_cache.BUILD_SOURCES:
        src, dst = package / name, copy / name
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(src, dst) if src.is_dir() else shutil.copy(src, dst)
    monkeypatch.setattr(model_cache, "_PACKAGE", copy)
    model_cache.source_hash.cache_clear()
    try:
        same = model_cache.source_hash()
        (copy / "harbour" / "textures.py").write_text(
            (copy / "harbour" / "textures.py").read_text() + "\n# edited\n")
        model_cache.source_hash.cache_clear()
        edited = model_cache.source_hash()
    finally:
        model_cache.source_hash.cache_clear()
    assert same == real and edited != same


@pytest.mark.parametrize("renderer", ["classic", "filament"])
def test_a_harbour_read_back_renders_the_same_bytes(renderer, cache, tmp_path, monkeypatch):
    def plan(out: Path) -> RenderPlan:
        return RenderPlan(FormationConfig(frames=2, height=24, width=32), 1, out,
                          renderer=renderer)

    monkeypatch.setenv(model_cache.CACHE_ENV, "off")
    shard._compiled.cache_clear()
    render_dataset(plan(tmp_path / "built"), progress=False)  # a model built here
    built, _ = build_model(plan(tmp_path / "built"))
    monkeypatch.setenv(model_cache.CACHE_ENV, str(cache.parent))
    scene, look = plan(tmp_path).shard_look(0)
    key = shard.model_key(scene, look, shard.drones_of(plan(tmp_path).formation))
    assert model_cache.store(key, built)

    import simgen.harbour.build

    def no_build(*args, **kwargs):
        raise AssertionError("the harbour was built, not read from the cache")

    monkeypatch.setattr(simgen.harbour.build, "build_spec", no_build)
    shard._compiled.cache_clear()
    try:
        render_dataset(plan(tmp_path / "read"), progress=False)
    finally:
        shard._compiled.cache_clear()
    sha = [[s["sha256"] for s in read_dataset_json(tmp_path / d)["shards"]]
           for d in ("built", "read")]
    assert sha[0] == sha[1]
