"""Every program in bench/ and scripts/ runs, end to end, on tiny inputs (CI's smoke run).

A benchmark that does not start is found here, not on the first GPU lent: each program runs
as a user runs it (a fresh interpreter, from the checkout) and must exit 0 and print its
figures as one JSON object on its last line.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def run(args: list[str], tmp_path: Path, timeout: float = 600,
        env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run a program from the checkout with one torch thread (the test suite's setting)."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1",
           "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "TMPDIR": str(tmp_path),
           **(env or {})}
    done = subprocess.run(args, cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, f"{args} failed:\n{done.stderr[-3000:]}"
    return done


def last_json(done: subprocess.CompletedProcess) -> dict:
    return json.loads(done.stdout.strip().splitlines()[-1])


def tiny_run(root: Path, data: Path, name: str) -> Path:
    """A real two-epoch training run of a tiny network (for the scripts that read runs)."""
    from train.api import TrainConfig, train

    return train(TrainConfig(
        data=(str(data),), model="baseline", out=str(root / name), epochs=2, steps_per_epoch=1,
        batch_size=1, width_mult=0.25, feature_channels=16, decoder_channels=(8,) * 5,
        device="cpu", progress=False, val_fraction=0.25, test_fraction=0.25))


#: program -> its tiny arguments (``{tmp}`` is the test's tmp_path)
PROGRAMS: dict[str, list[str]] = {
    "bench/train.py": ["--tiny"],
    "bench/levers.py": ["--tiny", "--seeds", "0", "--arms", "ref", "skip", "class-weights",
                        "5x-frames", "seg-head", "init"],
    "bench/render.py": ["--frames", "2", "--height", "48", "--width", "64",
                        "--renderers", "classic", "--lens"],
    "scripts/lens_figure.py": ["--height", "24", "--width", "32", "--renderer", "classic",
                               "--out", "{tmp}/lens.png"],
    "bench/corrupt.py": ["--repeats", "1", "--frames", "4", "--frames-per-shard", "2"],
    "bench/jobs.py": ["--tiny"],
    "bench/scene_draw.py": ["--repeats", "1"],
    "scripts/realism.py": ["--frame", "0", "--height", "24", "--width", "32",
                           "--out", "{tmp}/realism.png"],
    "bench/export_hf.py": ["--frames", "8", "--frames-per-shard", "4", "--height", "24",
                           "--width", "32"],
    "bench/rerun.py": ["--steps", "1"],
    "bench/metadata.py": ["--tiny"],
    "bench/dispatch.py": ["--tiny"],
    "scripts/host_spread.py": ["results/paper-quick/results.json",
                               "results/second-host/quick-results.json"],
}
#: smoke-run by their own module's tests
#: (tests/test_render_memory.py; tests/test_docs.py builds the docs with the mkdocs hook)
ELSEWHERE = {"bench/soak.py", "scripts/docs_hooks.py"}


def test_every_program_is_covered():
    programs = {str(p.relative_to(REPO)) for p in (REPO / "bench").glob("*.py")}
    programs |= {str(p.relative_to(REPO)) for p in (REPO / "scripts").glob("*.py")}
    library = {"bench/synthetic.py", "bench/checkout.py"}  # imported by the benchmarks, not run
    covered = set(PROGRAMS) | ELSEWHERE | {"scripts/steps_probe.py", "scripts/stride_oracle.py"}
    assert programs - library == covered


@pytest.mark.parametrize("program", sorted(PROGRAMS))
def test_program_runs_on_tiny_inputs(program, tmp_path):
    args = [a.replace("{tmp}", str(tmp_path)) for a in PROGRAMS[program]]
    figures = last_json(run([sys.executable, program, *args], tmp_path))
    assert figures


def test_steps_probe_and_stride_oracle_on_real_runs(synthetic_dataset, tmp_path):
    data = synthetic_dataset(frames=8, frames_per_shard=2, height=32, width=40)
    runs = [tiny_run(tmp_path, data, name) for name in ("a", "b")]
    out = tmp_path / "probe.png"
    run([sys.executable, "scripts/steps_probe.py", "--out", str(out), *map(str, runs)],
        tmp_path)
    assert out.stat().st_size > 0
    report = last_json(run([sys.executable, "scripts/stride_oracle.py", str(data)], tmp_path))
    assert report["oracle_miou"][str(data)]["frames"] == 2


def test_gpu_script_rehearses_every_stage_on_the_cpu(tmp_path):
    """bench/gpu.sh --rehearse: the carried wheels install with --no-index into --target under
    Python 3.12 and meet every requirement beside the device's package list, under 64 MiB;
    every torch name the code uses is in torch 2.11; every stage runs tiny, one JSON line
    each (--prepare runs first where bench/gpu/wheels or bench/gpu/debs is empty)."""
    out = tmp_path / "out"
    done = run(["bash", "bench/gpu.sh", "--rehearse"], tmp_path, timeout=900,
               env={"PYTHON": sys.executable, "OUT": str(out)})
    stages = [line for line in done.stdout.splitlines() if line.startswith("== ")]
    assert stages[0].startswith("== rehearsal on the CPU")
    assert stages[-1].startswith("== done") and len(stages) == 9
    assert "failed" not in done.stdout
    lines = [json.loads(line) for line in (out / "gpu.jsonl").read_text().splitlines()]
    assert [s["stage"] for s in lines] == ["carried", "preflight", "render", "data", "train",
                                           "torchrun", "control"]
    assert all(s["status"] == "ok" for s in lines)
    assert lines[0]["result"]["stage"] == "torch_api" and lines[0]["result"]["ok"]
    assert "loader_samples_per_s" in lines[4]["result"]


def test_gpu_prepare_prints_a_call_that_fits():
    """The device call --prepare prints names the carried folders and fits 2,000 characters
    (read from the script, no download: --prepare itself runs in the rehearsal)."""
    script = (REPO / "bench" / "gpu.sh").read_text()
    cmd = script.split("cmd='")[1].split("'")[0]
    assert len(cmd) <= 2000 and 'carry=[\\"$G/wheels\\", \\"$G/debs\\"]' in script


def test_a_checkout_older_than_the_scenes_move_is_refused_with_the_copy(tmp_path):
    sys.path.insert(0, str(REPO / "bench"))
    from checkout import checkout_problem

    assert "no simgen/ there" in checkout_problem(tmp_path, "--baseline")
    (tmp_path / "simgen").mkdir()
    (tmp_path / "simgen" / "__init__.py").write_text("")
    (tmp_path / "scenes").mkdir()
    problem = checkout_problem(tmp_path, "--before")
    assert problem.startswith(f"--before {tmp_path}: its harbour data is in scenes/")
    assert f"cp -r {tmp_path / 'scenes'} {tmp_path / 'simgen' / 'scenes'}" in problem
    (tmp_path / "simgen" / "scenes").mkdir()
    assert checkout_problem(tmp_path, "--before") is None
    root = Path(__file__).resolve().parent.parent
    assert checkout_problem(root, "--baseline") is None  # this checkout itself
