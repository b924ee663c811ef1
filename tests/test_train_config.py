"""TrainConfig and its flags: library wording, flags derived from the fields, same defaults."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from simgen.core.errors import UsageError
from train.cli import add_evaluate_arguments, add_train_arguments, config_from_args
from train.config import ConfigError, TrainConfig


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"lr": -1}, "TrainConfig.lr must be > 0, got -1"),
        ({"model": "gcn"}, "TrainConfig.model must be one of: baseline, baseline-mp, mp, "
                           "mp-pose, mp-att, got 'gcn'"),
        ({"decoder_channels": (8, 8)}, "TrainConfig.decoder_channels must be 5 positive widths"),
        ({"val_fraction": 0.5, "test_fraction": 0.6},
         "TrainConfig.val_fraction and TrainConfig.test_fraction must be in [0, 1) and leave "
         "shards to train on, got 0.5 and 0.6"),
        ({"max_depth": -5.0}, "TrainConfig.max_depth must be > 0 metres, got -5.0"),
        ({"task": "seg", "select": "val_abs_rel"}, "TrainConfig.select needs a depth head"),
    ],
)
def test_library_errors_use_library_words(changes, message):
    with pytest.raises(ConfigError) as info:
        TrainConfig(data=("d",), **changes)
    assert message in str(info.value) and "--" not in str(info.value)
    assert isinstance(info.value, UsageError) and isinstance(info.value, ValueError)


def test_flag_defaults_are_the_dataclass_defaults():
    assert config_from_args(parse("--data", "d")) == TrainConfig(data=("d",))


def test_every_setting_has_one_flag_and_round_trips():
    argv = ["--data", "a", "--data", "b", "--model", "mp-att", "--task", "seg", "--out", "o",
            "--epochs", "3", "--batch-size", "2", "--lr", "0.01", "--weight-decay", "0.1",
            "--seed", "7", "--workers", "1", "--device", "cpu", "--resume", "--force",
            "--width-mult", "0.5", "--feature-channels", "32", "--encoder-weights", "w.pt",
            "--levels", "2", "--heads", "3", "--film-hidden", "16", "--comm-range", "30",
            "--decoder-channels", "8,8,8,8,4", "--depth-scale", "5", "--smooth-weight", "0",
            "--max-depth", "80", "--resize", "64", "80", "--val-fraction", "0.1",
            "--test-fraction", "0.3", "--steps-per-epoch", "5", "--no-progress",
            "--precision", "bf16", "--memory-format", "contiguous", "--schedule", "cosine",
            "--warmup-steps", "4", "--select", "val_miou", "--sync-bn", "--verify",
            "--decoder", "paper", "--class-weights", "sqrt-inv",
            "--init", "other.pt", "--init-parts", "encoder+decoder",
            "--message-init", "identity", "--cache-mb", "64"]
    config = config_from_args(parse(*argv))
    assert config == TrainConfig(
        data=("a", "b"), model="mp-att", task="seg", out="o", epochs=3, batch_size=2, lr=0.01,
        weight_decay=0.1, seed=7, workers=1, device="cpu", resume=True, force=True,
        width_mult=0.5, feature_channels=32, encoder_weights="w.pt", levels=2, heads=3,
        film_hidden=16, comm_range=30.0, decoder_channels=(8, 8, 8, 8, 4), depth_scale=5.0,
        smooth_weight=0.0, max_depth=80.0, resize=(64, 80), val_fraction=0.1,
        test_fraction=0.3, steps_per_epoch=5, progress=False, precision="bf16",
        memory_format="contiguous", schedule="cosine", warmup_steps=4, select="val_miou",
        sync_bn=True, verify=True, decoder="paper", class_weights="sqrt-inv", init="other.pt",
        init_parts="encoder+decoder", message_init="identity", cache_mb=64,
    )
    # every field but those the data fills in was set from a flag above
    unset = {f.name for f in dataclasses.fields(TrainConfig)
             if getattr(config, f.name) == f.default}
    # (--val-data/--test-data turn the fractions set above off: test_lab_split.py)
    # --seg-head separate needs --task both, the default: set on its own below
    assert unset == {"image_size", "num_classes", "num_cameras", "seg_head",
                     "val_data", "test_data"}
    assert config_from_args(parse("--data", "d", "--seg-head", "separate")).seg_head == "separate"


def test_a_config_saved_before_the_decoder_flag_reads_as_the_papers():
    saved = TrainConfig(data=("d",)).to_json()
    for name in ("decoder", "seg_head", "class_weights", "init"):
        del saved[name]
    old = TrainConfig.from_json(saved)
    assert (old.decoder, old.seg_head, old.class_weights) == ("paper", "shared", "none")
    assert TrainConfig.from_json(TrainConfig(data=("d",), decoder="skip").to_json()).decoder \
        == "skip"


def test_levers_that_need_a_segmentation_head_are_refused_without_one():
    with pytest.raises(ConfigError, match="seg_head needs two heads"):
        TrainConfig(data=("d",), task="seg", seg_head="separate")
    with pytest.raises(ConfigError, match="class_weights needs a segmentation head"):
        TrainConfig(data=("d",), task="depth", class_weights="sqrt-inv")


def test_data_is_required_and_out_defaults_to_none(capsys):
    with pytest.raises(SystemExit):
        parse("--model", "mp")
    assert "--data" in capsys.readouterr().err
    assert parse("--data", "d").out is None


def test_evaluate_flags_keep_their_defaults():
    parser = argparse.ArgumentParser()
    add_evaluate_arguments(parser)
    args = parser.parse_args(["--checkpoint", "c.pt", "--data", "d", "--data", "e"])
    assert vars(args) == {"checkpoint": "c.pt", "data": ["d", "e"], "split": "all",
                          "json": None, "device": "auto", "batch_size": None, "workers": 0,
                          "progress": True, "force": False}
