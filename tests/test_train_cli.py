"""``simgen train`` / ``simgen evaluate``: run folder, evaluate JSON, resume, errors, torchrun."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

import train.loop
from simgen.cli import main
from train.api import TrainConfig, evaluate, load_checkpoint

REPO = Path(__file__).resolve().parents[1]
TINY = ["--width-mult", "0.25", "--feature-channels", "16", "--decoder-channels",
        "8,8,8,8,8", "--batch-size", "2", "--no-progress", "--lr", "1e-3"]
METRIC_KEYS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3", "miou")


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def env() -> dict[str, str]:
    """Subprocess environment that finds this checkout's packages, one thread each."""
    path = os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path, "OMP_NUM_THREADS": "1"}


@pytest.fixture
def dataset(synthetic_dataset):
    return synthetic_dataset("clean", frames=8, frames_per_shard=2, height=32, width=32)


def run_train(data: Path, out: Path, *extra: str, model: str = "mp-pose") -> int:
    return main(["train", "--data", str(data), "--model", model, "--task", "both",
                 "--out", str(out), "--epochs", "2", *TINY, *extra])


def test_train_writes_run_folder_and_evaluate_reproduces_validation(dataset, tmp_path, capsys):
    out = tmp_path / "run"
    assert run_train(dataset, out) == 0
    assert {p.name for p in out.iterdir()} == {"config.json", "run.json", "metrics.jsonl",
                                               "last.pt", "best.pt"}
    config = TrainConfig.from_json(json.loads((out / "config.json").read_text()))
    assert config.model == "mp-pose" and config.image_size == (32, 32)
    assert config.num_cameras == 5 and config.num_classes == 11
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in records] == [1, 2]
    for key in ("train_loss", "val_loss", "lr", "seconds", "val_abs_rel", "val_miou"):
        assert key in records[0]
    run = json.loads((out / "run.json").read_text())
    splits = {k: v[str(dataset)] for k, v in run["splits"].items()}
    assert splits == {"train": ["shard-00000.h5", "shard-00001.h5"], "val": ["shard-00002.h5"],
                      "test": ["shard-00003.h5"]}
    assert run["bandwidth"]["message_bytes"] == 16 * 1 * 1 * 4
    ckpt = load_checkpoint(out / "best.pt")
    assert ckpt["class_names"][2] == "ground" and ckpt["normalization"]["std"][0] == 0.229

    best = [r for r in records if r["best"]][-1]
    capsys.readouterr()
    result_path = tmp_path / "metrics.json"
    assert main(["evaluate", "--checkpoint", str(out / "best.pt"), "--data", str(dataset),
                 "--split", "val", "--json", str(result_path), "--no-progress"]) == 0
    printed = json.loads(capsys.readouterr().out)
    result = json.loads(result_path.read_text())
    assert printed == result
    for key in METRIC_KEYS:
        assert result[key] == pytest.approx(best[f"val_{key}"], rel=1e-5, abs=1e-9), key
    assert result["per_class_iou"] == pytest.approx(best["val_per_class_iou"], nan_ok=True)
    assert result["loss"] == pytest.approx(best["val_loss"], rel=1e-5)
    # a clean dataset: every camera is clean, the noisy group is empty
    assert result["clean"]["abs_rel"] == pytest.approx(result["abs_rel"])
    assert result["noisy"]["images"] == 0 and result["noisy"]["abs_rel"] is None


def test_evaluate_groups_noisy_and_clean_cameras(dataset, synthetic_dataset, tmp_path):
    noisy = synthetic_dataset("noisy", frames=4, frames_per_shard=2, height=32, width=32,
                              noisy_cameras=2)
    out = tmp_path / "run"
    assert run_train(dataset, out, "--epochs", "1", "--task", "depth", model="mp") == 0
    result = evaluate(out / "last.pt", [noisy], device="cpu")
    assert result["frames"] == 4 and result["images"] == 20
    assert result["noisy"]["images"] == 8 and result["clean"]["images"] == 12
    assert "miou" not in result  # a depth-only model reports depth errors only
    weighted = (8 * result["noisy"]["abs_rel"] + 12 * result["clean"]["abs_rel"]) / 20
    assert result["abs_rel"] == pytest.approx(weighted)


def test_resume_continues_and_refuses_another_model(dataset, tmp_path, capsys):
    out = tmp_path / "run"
    assert run_train(dataset, out, "--epochs", "1") == 0
    assert run_train(dataset, out) == 2  # exists: needs --resume or --force
    assert "--resume" in capsys.readouterr().err
    assert run_train(dataset, out, "--resume") == 0
    epochs = [json.loads(x)["epoch"] for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert epochs == [1, 2]
    assert load_checkpoint(out / "last.pt")["epoch"] == 2
    capsys.readouterr()
    assert run_train(dataset, out, "--resume", "--epochs", "3", model="mp-att") == 2
    err = capsys.readouterr().err
    assert "model 'mp-pose' (now 'mp-att')" in err and err.count("\n") == 1
    assert run_train(dataset, out, "--force", "--epochs", "1") == 0
    assert len((out / "metrics.jsonl").read_text().splitlines()) == 1


def test_nan_loss_stops_with_epoch_and_step_and_keeps_last_checkpoint(
    dataset, tmp_path, capsys, monkeypatch
):
    out = tmp_path / "run"
    assert run_train(dataset, out, "--epochs", "1") == 0
    before = (out / "last.pt").read_bytes()
    real = train.loop.total_loss
    calls = {"n": 0}

    def poisoned(*args, **kwargs):
        parts = real(*args, **kwargs)
        calls["n"] += 1
        if calls["n"] == 2:
            parts["loss"] = parts["loss"] * float("nan")
        return parts

    monkeypatch.setattr(train.loop, "total_loss", poisoned)
    capsys.readouterr()
    assert run_train(dataset, out, "--resume", "--epochs", "3") == 2
    err = capsys.readouterr().err
    assert "loss became nan at epoch 2, step 2" in err and "last.pt keeps epoch 1" in err
    assert (out / "last.pt").read_bytes() == before


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--model", "gcn"], "--model gcn: must be one of: baseline, baseline-mp, mp"),
        (["--task", "flow"], "--task flow: must be one of: depth, seg, both"),
        (["--levels", "0"], "--levels 0: must be between 1 and 8"),
        (["--decoder-channels", "8,8"], "--decoder-channels 8,8: must be 5 positive widths"),
        (["--lr", "-1"], "--lr -1: must be > 0"),
        (["--resize", "4", "4"], "--resize 4 4: must be H W, each at least 8 pixels"),
        (["--val-fraction", "0.5", "--test-fraction", "0.6"],
         "--val-fraction 0.5 --test-fraction 0.6: must be in [0, 1) and leave shards"),
        (["--max-depth", "-5"], "--max-depth -5: must be > 0 metres"),
        (["--precision", "fp8"], "--precision fp8: must be one of: fp32, bf16, fp16"),
        (["--precision", "fp16", "--device", "cpu"], "--precision fp16: needs CUDA"),
        (["--memory-format", "nhwc"], "--memory-format nhwc: must be one of: channels_last"),
        (["--schedule", "step"], "--schedule step: must be one of: constant, cosine, onecycle"),
        (["--warmup-steps", "-1"], "--warmup-steps -1: must be 0 or more"),
        (["--select", "val_rmse"], "--select val_rmse: must be one of: val_loss, val_miou"),
        (["--task", "depth", "--select", "val_miou"],
         "--select val_miou: needs a segmentation head"),
        (["--decoder", "unet"], "--decoder unet: must be one of: paper, skip"),
        (["--task", "seg", "--seg-head", "separate"], "--seg-head separate: needs two heads"),
        (["--task", "depth", "--class-weights", "sqrt-inv"],
         "--class-weights sqrt-inv: needs a segmentation head"),
        (["--class-weights", "inv"], "--class-weights inv: must be one of: none, sqrt-inv"),
        (["--init", "nope.pt"], "--init nope.pt: no such file"),
    ],
)
def test_bad_train_flags_are_one_line_exit_2(dataset, tmp_path, capsys, argv, message):
    code = main(["train", "--data", str(dataset), "--out", str(tmp_path / "r"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1
    assert not (tmp_path / "r").exists()


def test_bad_data_and_checkpoints(dataset, synthetic_dataset, tmp_path, capsys):
    assert main(["train", "--data", str(tmp_path / "nothing"), "--out", str(tmp_path / "r")]) == 2
    assert "no such dataset directory" in capsys.readouterr().err
    four = synthetic_dataset("four", cameras=4, height=32, width=32)
    assert main(["train", "--data", str(dataset), "--data", str(four)]) == 2
    assert "camera count" in capsys.readouterr().err
    out = tmp_path / "run"
    assert run_train(dataset, out, "--epochs", "1", model="mp") == 0
    capsys.readouterr()
    assert main(["evaluate", "--checkpoint", str(out / "last.pt"), "--data", str(four)]) == 2
    assert "4 cameras, the model was trained with 5" in capsys.readouterr().err
    # a checkpoint whose weights belong to another model than its config says
    ckpt = torch.load(out / "last.pt", weights_only=True)
    ckpt["config"]["model"] = "mp-att"
    torch.save(ckpt, tmp_path / "other.pt")
    assert main(["evaluate", "--checkpoint", str(tmp_path / "other.pt"),
                 "--data", str(dataset)]) == 2
    assert "weights do not fit the model" in capsys.readouterr().err
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    assert main(["evaluate", "--checkpoint", str(tmp_path / "junk.pt"),
                 "--data", str(dataset)]) == 2
    assert "not a simgen-train checkpoint" in capsys.readouterr().err


def test_cli_module_does_not_import_torch():
    code = "import sys, train.cli, simgen.cli; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, env=env(), cwd=REPO)


def test_python_dash_m_train(dataset, tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "train", "--data", str(dataset), "--out", str(out),
           "--epochs", "1", "--steps-per-epoch", "1", *TINY]
    subprocess.run(cmd, check=True, env=env(), cwd=tmp_path, capture_output=True)
    assert (out / "best.pt").is_file()


@pytest.mark.slow
def test_torchrun_two_cpu_processes(dataset, tmp_path):
    torchrun = shutil.which("torchrun", path=os.path.dirname(sys.executable))
    if torchrun is None:
        pytest.skip("torchrun is not installed beside this python")
    out = tmp_path / "run"
    cmd = [torchrun, "--standalone", "--nproc_per_node", "2", "-m", "train", "--data",
           str(dataset), "--model", "mp-att", "--out", str(out), "--epochs", "1",
           "--device", "cpu", *TINY]
    done = subprocess.run(cmd, env=env(), cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads((out / "run.json").read_text())["world_size"] == 2
    record = json.loads((out / "metrics.jsonl").read_text())
    assert record["steps"] == 1  # 4 train frames / (2 processes x batch 2)
    # validation was split over the two processes and all-reduced: evaluate agrees
    result = evaluate(out / "best.pt", [dataset], split="val", device="cpu")
    assert result["images"] == record["val_images"] == 10
    assert result["abs_rel"] == pytest.approx(record["val_abs_rel"], rel=1e-5)
