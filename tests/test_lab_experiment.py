"""``simgen experiment paper --tiny``: both tables filled with the unseen-harbour column, the
seed spread and what made the numbers; no trajectory in two splits; resuming after an
interruption without redoing finished runs; the table layout, the claim counts and their
verdicts on hand-made numbers."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import pytest  # noqa: E402

from lab.claims import claims, verdicts  # noqa: E402
from lab.experiment import SCALES, experiment_runs  # noqa: E402
from lab.paper import paper_value  # noqa: E402
from lab.scale import NOISE_LEVELS  # noqa: E402
from lab.tables import markdown_table  # noqa: E402
from lab.warm import WARM_START  # noqa: E402
from simgen.cli import main  # noqa: E402
from simgen.overlap import PAPER_OVERLAP_RATIO  # noqa: E402

pytest.importorskip("torch")

NUMBER = re.compile(r"^(\*\*|<u>)?\d+\.\d{4}(\*\*|</u>)?$")
#: The interruption comes after this many runs have trained (the last of them not evaluated).
INTERRUPT_AT = 4


class Interrupted(RuntimeError):
    pass


pytestmark = pytest.mark.usefixtures("one_torch_thread")
#: Every run of the tiny experiment: the tables' rows, the spread's second seed, and the
#: decoder ablation.
RUNS = experiment_runs(SCALES["tiny"])


def _fingerprint(paths: list[Path]) -> dict[Path, tuple[int, str]]:
    return {p: (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
            for p in paths}


@pytest.fixture(scope="module")
def experiment(tmp_path_factory, one_torch_thread) -> dict:
    """Run the tiny experiment, interrupt it while its 4th run is being evaluated, then run it
    again to the end; record which runs the second invocation trained."""
    import train.api

    out = tmp_path_factory.mktemp("exp") / "paper"
    real_train = train.api.train
    calls: list[tuple[str, bool]] = []

    def interrupting_train(config):
        calls.append((Path(config.out).name, config.resume))
        run = real_train(config)
        if len(calls) == INTERRUPT_AT:
            raise Interrupted("stopped after training, before evaluation")
        return run

    args = ["experiment", "paper", "--tiny", "--out", str(out), "--no-progress"]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(train.api, "train", interrupting_train)
        with pytest.raises(Interrupted):
            main(args)
    first = list(calls)
    finished = [out / "runs" / name for name, _ in first[:INTERRUPT_AT - 1]]
    before = _fingerprint([p for d in finished for p in sorted(d.iterdir())]
                          + sorted((out / "data").glob("*/*")))
    calls.clear()

    def counting_train(config):
        calls.append((Path(config.out).name, config.resume))
        return real_train(config)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(train.api, "train", counting_train)
        assert main(args) == 0
    return {"out": out, "first": first, "second": list(calls), "before": before}


def test_resume_skips_finished_runs(experiment: dict) -> None:
    names = [WARM_START] + [spec.name for spec in RUNS]
    assert [n for n, _ in experiment["first"]] == names[:INTERRUPT_AT]
    # The second invocation trains only what was not finished; the interrupted run (trained,
    # not evaluated) continues from its last.pt instead of starting over.
    second = experiment["second"]
    assert [n for n, _ in second] == names[INTERRUPT_AT - 1:]
    assert second[0] == (names[INTERRUPT_AT - 1], True)
    assert not any(resume for _, resume in second[1:])
    # Finished runs and the datasets were not rewritten.
    before = experiment["before"]
    assert _fingerprint(list(before)) == before
    for name in names[1:]:
        assert (experiment["out"] / "runs" / name / "result.json").is_file()


def test_every_run_starts_from_the_warm_start_trained_on_training_flights_only(
        experiment: dict) -> None:
    out = experiment["out"]
    results = json.loads((out / "results.json").read_text())
    warm = results["warm_start"]
    assert warm["steps"] == SCALES["tiny"].warm_start and warm["model"] == "baseline"
    # Every formation's clean training flights, and nothing a run is scored on.
    assert sorted(warm["data"]) == sorted(f"{f}-train0" for f in ("pose", "circle", "rotation"))
    assert all("-val" in name for name in warm["val_data"])
    assert (out / warm["checkpoint"]).is_file()
    for run in results["runs"]:
        assert out / run["config"]["init"] == out / "runs" / WARM_START / "best.pt"
        # its decoder too, but for the ablation's other decoder, which takes the encoder only
        ablation = run["decoder_override"] not in (None, SCALES["tiny"].decoder)
        assert run["config"]["init_parts"] == ("encoder" if ablation else "encoder+decoder")
    # A run's encoder and decoder began as the warm start's: after its few Adam steps (each
    # moves a weight by at most about lr) they are still within lr x steps of it. A run of
    # another seed, whose random weights differ from the warm start's, would fail this.
    from train.checkpoint import load_checkpoint

    def encoder(path: Path) -> dict:
        return {k: v.float() for k, v in load_checkpoint(path)["model"].items()
                if k.startswith(("encoder.", "decoder.")) and "running_" not in k
                and "num_batches" not in k}

    start = encoder(out / warm["checkpoint"])
    assert any(k.startswith("decoder.") for k in start)
    spec = next(s for s in RUNS if s.seed == 1)
    run = next(r for r in results["runs"] if r["seed_offset"] == 1)
    steps = run["config"]["epochs"] * run["config"]["steps_per_epoch"]
    moved = max(float((v - start[k]).abs().max())
                for k, v in encoder(out / "runs" / spec.name / "last.pt").items())
    assert moved <= 1.01 * run["config"]["lr"] * steps, moved


def _section(markdown: str, title: str) -> str:
    start = markdown.index(title)
    end = markdown.find("\n## ", start + 1)
    return markdown[start:end if end > 0 else None]


def test_tables_have_every_cell(experiment: dict) -> None:
    out = experiment["out"]
    text = (out / "tables.md").read_text()
    expected = {
        "## Table I": ["baseline", "baseline-mp", "mp-pose", "mp-att", "mp"],
        "## Table II": ["baseline", "baseline-mp", "mp-pose", "mp"] * 2,
    }
    for title, methods in expected.items():
        rows = [line.strip().strip("|").split("|") for line in _section(text, title).splitlines()
                if line.startswith("| ") and not line.startswith("| dataset")]
        assert [r[1].strip() for r in rows] == methods
        for r in rows:
            cells = [c.strip() for c in r[2:]]
            # 0, 1, 2 noisy cameras and the unseen harbour, four metrics each.
            assert len(cells) == 16 and all(NUMBER.match(c) for c in cells), r
    assert "Industrial-rotation" in _section(text, "## Table II")
    assert "(paper)" in text and "0.1174" in text  # the paper's mp-pose Abs Rel beside ours
    results = json.loads((out / "results.json").read_text())
    assert len(results["runs"]) == len(RUNS)
    for run in results["runs"]:
        for k in (*NOISE_LEVELS, "unseen"):
            m = run["metrics"][str(k)]
            assert all(m[key] is not None for key in ("abs_rel", "sq_rel", "rmse", "miou"))
        assert run["config"]["image_size"] == [32, 40]
    assert set(results["overlap"]) == {"pose", "circle", "rotation"}
    assert all(0 <= o["overlap_ratio"] <= 1 for o in results["overlap"].values())
    assert results["scale"]["name"] == "tiny" and results["machine"]["cpu_count"]
    assert (out / "chart.png").stat().st_size > 10_000
    assert (out / "curves.png").stat().st_size > 10_000
    assert "[unseen]" in _section(text, "## Table I")
    assert "Stride-oracle ceiling of the pose test flight" in _section(text, "## Table I")


def test_results_say_what_made_them(experiment: dict) -> None:
    out = experiment["out"]
    made = json.loads((out / "results.json").read_text())["provenance"]
    datasets = sorted(p for p in (out / "data").iterdir() if p.is_dir())
    assert sorted(made["datasets"]) == [p.name for p in datasets]
    for p in datasets:
        record = made["datasets"][p.name]
        assert record["manifest_sha256"] == hashlib.sha256(
            (p / "dataset.json").read_bytes()).hexdigest()
        shards = json.loads((p / "dataset.json").read_text())["shards"]
        assert record["shard_sha256"] == [s["sha256"] for s in shards]
    renderer = made["renderer"]
    assert renderer["renderer"] in ("filament", "classic")
    assert isinstance(renderer["driver"], str) and renderer["driver"]
    assert made["cpu"]["count"] and made["cpu"]["model"]
    import mujoco
    import numpy

    assert made["versions"]["mujoco"] == mujoco.__version__
    assert made["versions"]["numpy"] == numpy.__version__
    assert {"simgen", "torch"} <= set(made["versions"])
    assert made["training"] == {"jobs": 1, "torch_threads_per_job": 1}  # one_torch_thread


def test_seed_spread_is_mean_and_std_over_seeds(experiment: dict) -> None:
    from lab.spread import mean_std

    out = experiment["out"]
    section = _section((out / "tables.md").read_text(), "## Seed spread")
    runs = json.loads((out / "results.json").read_text())["runs"]
    miou = [r["metrics"]["0"]["miou"] for r in runs
            if (r["formation"], r["model"], r["decoder_override"], r["noise_override"])
            == ("pose", "baseline", None, None)]
    assert len(miou) == SCALES["tiny"].seeds
    mean, std = mean_std(miou)
    row = next(line for line in section.splitlines() if line.startswith("| baseline |"))
    assert f"{mean:.4f} ± {std:.4f}" in row


def _trajectory(dataset: Path) -> tuple[str, int, int]:
    """(formation, harbour seed, path seed) of a dataset, through a corrupted copy's source."""
    meta = json.loads((dataset / "dataset.json").read_text())
    while "render" not in meta:
        dataset = Path(meta["source"])
        meta = json.loads((dataset / "dataset.json").read_text())
    f = meta["render"]["formation"]
    return f["formation"], f["seed"], f.get("path_seed", f["seed"])


def _poses(dataset: Path) -> set[bytes]:
    import h5py

    out = set()
    for shard in sorted(dataset.glob("shard-*.h5")):
        with h5py.File(shard, "r") as f:
            out |= {frame.tobytes() for frame in f["pose"][:]}
    return out


def test_no_trajectory_lies_in_two_splits(experiment: dict) -> None:
    """Every run trains on flights that neither its validation nor any scored dataset flies,
    and no frame it is scored on was seen in training; the unseen harbour is in no training
    set at all."""
    out = experiment["out"]
    runs = json.loads((out / "results.json").read_text())["runs"]
    trained_harbours = set()
    for run in runs:
        config = run["config"]
        train = {_trajectory(out / d) for d in config["data"]}
        val = {_trajectory(out / d) for d in config["val_data"]}
        scored = {_trajectory(out / d) for m in run["metrics"].values() for d in m["data"]}
        assert train and scored
        assert not train & val and not train & scored and not val & scored, run["directory"]
        assert all(m["split"] == "all" for m in run["metrics"].values())  # whole flights
        seen = set().union(*(_poses(out / d) for d in config["data"]))
        for m in run["metrics"].values():
            for d in m["data"]:
                assert not seen & _poses(out / d), (run["directory"], d)
        trained_harbours |= {(f, h) for f, h, _ in train}
        unseen = {_trajectory(out / d) for d in run["metrics"]["unseen"]["data"]}
        assert {(f, h) for f, h, _ in unseen}.isdisjoint(trained_harbours)


def test_results_name_paths_inside_the_workspace_only(experiment: dict) -> None:
    """``results.json`` records every dataset, run and checkpoint relative to the workspace:
    no machine's folders, and it reads the same when the workspace is moved."""
    out = experiment["out"]
    text = (out / "results.json").read_text()
    assert str(out) not in text and str(out.resolve()) not in text
    run = json.loads(text)["runs"][0]
    assert run["directory"] == f"runs/{run['config']['out'].rpartition('/')[2]}"
    assert all((out / d / "dataset.json").is_file() for d in run["config"]["data"])
    assert (out / run["metrics"]["0"]["checkpoint"]).is_file()


def test_workspace_relative_rewrites_paths_under_its_root_only(tmp_path: Path) -> None:
    from lab.workspace import Workspace

    ws = Workspace(tmp_path / "ws", "experiment", SCALES["tiny"], seed=0, force=False,
                   outputs=())
    root = tmp_path / "ws"
    doc = {"runs": [{"directory": str(root / "runs" / "a"), "data": [root / "data" / "x"],
                     "name": "baseline", "steps": 3, "other": str(tmp_path / "wsx" / "y")}],
           "here": str(root)}
    assert ws.relative(doc) == {
        "runs": [{"directory": "runs/a", "data": ["data/x"], "name": "baseline", "steps": 3,
                  "other": str(tmp_path / "wsx" / "y")}], "here": "."}


def test_markdown_table_bold_best_underline_second() -> None:
    values = {("A", "m1"): 0.3, ("A", "m2"): 0.1, ("A", "m3"): 0.2, ("B", "m1"): 0.5}

    def value(dataset, method, noisy, key):
        v = values.get((dataset, method))
        return None if v is None else (v if key != "miou" else 1 - v)

    table = markdown_table([("A", "m1"), ("A", "m2"), ("A", "m3"), ("B", "m1")], value,
                           noise_levels=(0,))
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in table.splitlines()[2:]]
    # Lower is better for the depth errors, higher for mIoU (= 1 - v here).
    assert rows[0] == ["A", "m1", "0.3000", "0.3000", "0.3000", "0.7000"]
    assert rows[1] == ["", "m2", "**0.1000**", "**0.1000**", "**0.1000**", "**0.9000**"]
    assert rows[2] == ["", "m3", "<u>0.2000</u>", "<u>0.2000</u>", "<u>0.2000</u>",
                       "<u>0.8000</u>"]
    assert rows[3] == ["B", "m1", "**0.5000**", "**0.5000**", "**0.5000**", "**0.5000**"]


def test_claims_on_the_papers_numbers() -> None:
    text = "\n".join(claims(paper_value, PAPER_OVERLAP_RATIO))
    # by content, not by line index: each claim is counted somewhere in the text
    # over every noise level, as the paper words it: 12 cells of pose, rotation's clean Abs
    # Rel (0.1173 against the baseline's 0.1107) the one the paper loses
    assert "- Industrial-pose: mp-pose beats baseline in 12 of 12 cells" in text
    assert "- Industrial-rotation: mp-pose beats baseline in 11 of 12 cells" in text
    assert "baseline-mp is the worst method in 12 of 12 cells" in text
    assert "overlap more" in text


def test_verdicts_are_recounted_from_the_numbers() -> None:
    """The paper against itself agrees on every claim; numbers where the baseline wins every
    cell and baseline-mp is never the worst disagree on both counted claims."""
    same = verdicts(paper_value, paper_value, PAPER_OVERLAP_RATIO, PAPER_OVERLAP_RATIO)
    assert [line.split(":")[0] for line in same] == ["- **Agrees"] * 3

    def flipped(dataset, method, noisy, key):
        v = paper_value(dataset, "baseline" if method == "mp-pose" else
                        "mp-pose" if method == "baseline" else method, noisy, key)
        if method == "baseline-mp" and v is not None:
            v = paper_value(dataset, "mp-pose", noisy, key)  # ties the best, never the worst
        return v

    lines = verdicts(flipped, paper_value, PAPER_OVERLAP_RATIO, PAPER_OVERLAP_RATIO)
    assert lines[0].startswith("- **Disagrees: mp-pose beats baseline**: pose 0/12 "
                               "(paper 12/12)")
    assert lines[1].startswith("- **Disagrees: baseline-mp is the worst method**: pose 0/12")


def test_overlap_claim_calls_gains_within_a_point_a_tie() -> None:
    """mp-pose over mp by -0.44 % on circle and -0.45 % on rotation (the 0.2.0 run's figures),
    or -6.3 % and -6.4 % (its quick run's), lie within the seed spread: no side has the larger
    gain, so the verdict cannot be told; gains 2 points apart put the larger gain on circle,
    where the views overlap more."""

    def gained(circle: float, rotation: float):
        def value(dataset, method, noisy, key):
            if method != "mp-pose":
                return paper_value(dataset, method, noisy, key)
            v = paper_value(dataset, "mp", noisy, key)
            g = circle if dataset == "Industrial-circle" else rotation
            # every cell gains g relative to mp: higher-is-better up, lower-is-better down
            return None if v is None else v * (1 + g) if key == "miou" else v * (1 - g)
        return value

    tied = gained(-0.0044, -0.0045)
    text = "\n".join(claims(tied, PAPER_OVERLAP_RATIO))
    assert "Industrial-circle (overlap 24.4%): -0.4%; Industrial-rotation (overlap 18.4%): " \
        "-0.4% -> the gains lie within 1 point (a tie): no difference to compare" in text
    line = verdicts(tied, paper_value, PAPER_OVERLAP_RATIO, PAPER_OVERLAP_RATIO)[-1]
    assert line.startswith("- **Cannot tell: spatial encoding helps more")
    assert line.endswith("(paper +1.4%, -5.5%); ours lie within 1 point, a tie")
    assert verdicts(gained(-0.063, -0.064), paper_value, PAPER_OVERLAP_RATIO,
                    PAPER_OVERLAP_RATIO)[-1].startswith("- **Cannot tell:")

    apart = gained(-0.030, -0.050)
    assert "-> the larger gain is where the views overlap more" in \
        "\n".join(claims(apart, PAPER_OVERLAP_RATIO))
    line = verdicts(apart, paper_value, PAPER_OVERLAP_RATIO, PAPER_OVERLAP_RATIO)[-1]
    assert line.startswith("- **Agrees: spatial encoding") and "-3.0% on circle" in line
    reversed_ = verdicts(gained(-0.050, -0.030), paper_value, PAPER_OVERLAP_RATIO,
                         PAPER_OVERLAP_RATIO)[-1]
    assert reversed_.startswith("- **Disagrees: spatial encoding")


def test_unknown_experiment_is_rejected(capsys) -> None:
    with pytest.raises(SystemExit) as e:
        main(["experiment", "table3", "--tiny"])
    assert e.value.code == 2
    assert "invalid choice: 'table3'" in capsys.readouterr().err


@pytest.mark.slow
def test_jobs_give_the_same_data_and_numbers_as_one_step_at_a_time(experiment: dict, tmp_path,
                                                                   capsys) -> None:
    """``--jobs 2`` renders and corrupts two datasets at once and trains two runs at once:
    every shard has the bytes of the one-at-a-time experiment, every metric its value."""
    out = tmp_path / "jobs"
    args = ["experiment", "paper", "--tiny", "--out", str(out), "--no-progress", "--jobs", "2",
            "--threads", "1"]
    assert main(args) == 0
    log = capsys.readouterr().out
    assert re.search(r"\] render \S+pose-train0 .*\(job started\)", log)
    assert re.search(r"\] corrupt \S+pose-train0-noisy2 .*\(job started\)", log)
    assert re.search(r"\] pose-train0-noisy2 done", log)

    def shards(root: Path) -> dict:
        datasets = json.loads((root / "results.json").read_text())["provenance"]["datasets"]
        return {name: d["shard_sha256"] for name, d in datasets.items()}

    ours_data, theirs_data = shards(out), shards(experiment["out"])
    assert len(ours_data) == len(list((experiment["out"] / "data").iterdir())) > 10
    assert ours_data == theirs_data

    def metrics(root: Path) -> dict:
        runs = json.loads((root / "results.json").read_text())["runs"]
        return {Path(r["directory"]).name: r["metrics"] for r in runs}

    # The same runs to float rounding (another process may sum in another order).
    ours, theirs = metrics(out), metrics(experiment["out"])
    assert ours.keys() == theirs.keys()
    for key, levels in ours.items():
        for k, m in levels.items():
            for name in ("abs_rel", "sq_rel", "rmse", "miou"):
                assert m[name] == pytest.approx(theirs[key][k][name], rel=1e-6), (key, k, name)
    assert [line for line in (out / "tables.md").read_text().splitlines() if "| " in line] == \
        [line for line in (experiment["out"] / "tables.md").read_text().splitlines()
         if "| " in line]


def test_bad_jobs_is_a_usage_error(tmp_path: Path, capsys) -> None:
    assert main(["experiment", "paper", "--tiny", "--out", str(tmp_path / "e"),
                 "--jobs", "0"]) == 2
    assert "--jobs 0 must be at least 1" in capsys.readouterr().err
    assert not (tmp_path / "e").exists()


def test_workspace_resumes_across_a_reworded_budget_but_not_another_scale(tmp_path) -> None:
    from dataclasses import replace

    from lab.scale import TINY
    from lab.workspace import Workspace
    from simgen.core.errors import UsageError

    root = tmp_path / "ws"
    Workspace(root, "experiment paper", TINY, 0, False, ()).open()
    marker = root / "workspace.json"
    old = json.loads(marker.read_text())
    old["scale"]["budget"] = "an older version's wording"
    marker.write_text(json.dumps(old))
    Workspace(root, "experiment paper", TINY, 0, False, ())  # accepted
    with pytest.raises(UsageError, match="another scale"):
        Workspace(root, "experiment paper", replace(TINY, steps=2), 0, False, ())


def test_the_two_by_two_control_tells_message_passing_from_noise(experiment: dict) -> None:
    """On pose at every seed, the baseline and mp-pose trained on clean data only and on every
    noise level; the noise-trained baseline on circle and rotation at one seed; a table of the
    four cells with each factor's margin and its Welch test; every run from the same warm
    start for the same steps."""
    out = experiment["out"]
    runs = json.loads((out / "results.json").read_text())["runs"]
    cells = {(r["formation"], r["model"], tuple(r["trained_on_noise_levels"])) for r in runs}
    for model in ("baseline", "mp-pose"):
        assert ("pose", model, (0,)) in cells and ("pose", model, (0, 1, 2)) in cells
    for formation in ("circle", "rotation"):
        assert (formation, "baseline", (0, 1, 2)) in cells
    seeds = SCALES["tiny"].seeds
    pose = [r for r in runs if r["formation"] == "pose" and r["decoder_override"] is None
            and r["model"] in ("baseline", "mp-pose")]
    assert len(pose) == 4 * seeds
    steps = {r["config"]["epochs"] * r["config"]["steps_per_epoch"] for r in pose}
    assert steps == {SCALES["tiny"].steps} and len({r["config"]["init"] for r in pose}) == 1
    section = _section((out / "tables.md").read_text(), "## Trained on noise x message passing")
    rows = [line for line in section.splitlines() if line.startswith("| clean")]
    assert len(rows) == 4 and all(f"| {seeds} |" in row for row in rows)
    assert "message passing (mp-pose - baseline), trained on noise: [0] " in section
    assert "noise exposure (noisy - clean), baseline: [0] " in section and "(p " in section
    assert "Industrial-circle (single seed)" in section
    text = (out / "tables.md").read_text()
    assert "None of the paper's claims can be told at the tiny scale" in text
    assert "host-to-host spread" in _section(text, "## Seed spread")
    assert "common [0]" in _section(text, "## mIoU over the classes present in every formation")


def test_report_rewrites_the_tables_from_results_json_alone(experiment: dict, tmp_path,
                                                            capsys) -> None:
    """``--report`` on a folder holding only ``results.json`` writes the tables the run wrote
    (the header says they were rewritten), and the chart; no curves without the runs."""
    out = tmp_path / "copy"
    out.mkdir()
    (out / "results.json").write_bytes((experiment["out"] / "results.json").read_bytes())
    assert main(["experiment", "paper", "--report", "--out", str(out)]) == 0
    assert f"rewrote {out / 'tables.md'}" in capsys.readouterr().out
    ran = (experiment["out"] / "tables.md").read_text()
    rewritten = (out / "tables.md").read_text()
    note = "These tables were rewritten from results.json by `simgen experiment paper --report`"
    assert note in rewritten and note not in ran
    line = next(x for x in rewritten.splitlines() if x.startswith(note))
    assert rewritten.replace("\n" + line + "\n", "", 1) == ran
    assert (out / "chart.png").stat().st_size > 10_000
    assert not (out / "curves.png").exists()
    assert sorted(p.name for p in out.iterdir()) == ["chart.png", "results.json", "tables.md"]


def test_report_in_the_workspace_draws_the_curves_and_keeps_results_json(experiment: dict,
                                                                        tmp_path) -> None:
    import shutil

    out = tmp_path / "ws"
    shutil.copytree(experiment["out"], out, ignore=shutil.ignore_patterns("data"))
    (out / "curves.png").unlink()
    before = (out / "results.json").read_bytes()
    assert main(["experiment", "paper", "--report", "--out", str(out), "--quiet"]) == 0
    assert (out / "curves.png").stat().st_size > 10_000
    assert (out / "results.json").read_bytes() == before


def test_report_names_a_missing_or_broken_results_json(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "none"
    assert main(["experiment", "paper", "--report", "--out", str(missing)]) == 2
    err = capsys.readouterr().err
    assert f"{missing / 'results.json'} does not exist" in err and len(err.splitlines()) == 1
    assert not missing.exists()
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "results.json").write_text('{"scale": {"name": "tiny"}')
    assert main(["experiment", "paper", "--report", "--out", str(broken)]) == 2
    err = capsys.readouterr().err
    assert f"{broken / 'results.json'} is not a results.json of simgen experiment" in err
    assert sorted(p.name for p in broken.iterdir()) == ["results.json"]


def test_report_with_another_scale_flag_is_a_usage_error(experiment: dict, capsys) -> None:
    out = experiment["out"]
    before = (out / "tables.md").read_bytes()
    assert main(["experiment", "paper", "--quick", "--report", "--out", str(out)]) == 2
    assert "holds the tiny scale, not the quick scale; drop the size flag" in \
        capsys.readouterr().err
    assert (out / "tables.md").read_bytes() == before


def test_scales_round_trip_through_results_json() -> None:
    from lab.scale import Scale

    for name, scale in SCALES.items():
        assert Scale.from_json(json.loads(json.dumps(scale.to_json()))) == scale, name


def test_a_scale_without_its_own_host_spread_says_whose_it_borrows() -> None:
    from lab.experiment import support_note
    from lab.stats import HOST_SPREADS, host_spread

    for name, scale in SCALES.items():
        spread = host_spread(name)
        note = support_note(scale)
        assert f"{spread['miou']:.4f}" in note
        borrowed = f"measured at the {spread.scale} scale, not yet at the {name} scale"
        assert (borrowed in note) == (name not in HOST_SPREADS), name
