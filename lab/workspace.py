"""A workspace directory and its datasets: each flight's clean render and its noisy copies.

Layout: ``data/`` (datasets), ``runs/`` (training runs), ``workspace.json`` (command, scale,
seed) and the command's reports. Every finished step leaves a marker written atomically (a
dataset its ``dataset.json``), so running the same command again skips what is finished.

A scale with :class:`~lab.scale.Flights` renders several trajectories per formation,
``data/<formation>-<role><i>[-noisy<k>]`` (``pose-train0``, ``pose-val0``, ``pose-test0``,
``pose-unseen0``), and its runs train, validate and test on whole flights. Without flights a
formation is one trajectory, ``data/<formation>[-noisy<k>]``, split by shard.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from lab.scale import NOISE_LEVELS, Flight, RunSpec, Scale
from lab.stages import Stages
from simgen.core.errors import UsageError
from simgen.core.files import write_json_atomic

#: Marker files: a finished workspace step writes these last, atomically.
WORKSPACE_JSON = "workspace.json"
RESULT_JSON = "result.json"


class Workspace:
    """An output directory of ``simgen demo`` or ``simgen experiment``.

    Layout: ``data/`` (datasets), ``runs/`` (training runs, each with ``result.json`` once
    evaluated), ``workspace.json`` (command and scale) and the command's reports.

    Args:
        root: the directory.
        command: ``demo`` or ``experiment paper``.
        scale: the sizes.
        seed: render, corruption and training seed.
        force: delete what an earlier run wrote here first.
        outputs: report file names this command writes (deleted by ``force``).

    Raises:
        UsageError: ``root`` is a file, holds files that no simgen command wrote, or holds a
            workspace of another command, scale or seed (without ``force``).
    """

    def __init__(self, root: str | os.PathLike, command: str, scale: Scale, seed: int,
                 force: bool, outputs: Sequence[str], renderer: str = "filament") -> None:
        self.root = Path(root)
        self.command, self.scale, self.seed, self.renderer = command, scale, seed, renderer
        self.outputs = tuple(outputs)
        self.settings = {"command": command, "scale": scale.to_json(), "seed": seed,
                         "renderer": renderer}
        self._check(force)

    def _owned(self) -> list[Path]:
        names = {"data", "runs", WORKSPACE_JSON, *self.outputs}
        return [p for p in self.root.iterdir() if p.name in names or p.name.startswith(".")]

    def _check(self, force: bool) -> None:
        root = self.root
        if root.exists() and not root.is_dir():
            raise UsageError(f"--out {root} exists and is not a directory; choose another --out")
        if not root.is_dir() or not any(root.iterdir()):
            return
        marker = root / WORKSPACE_JSON
        if not marker.is_file():
            foreign = sorted(p.name for p in root.iterdir())
            raise UsageError(
                f"--out {root} already holds files that no simgen {self.command} wrote "
                f"({', '.join(foreign[:3])}{', ...' if len(foreign) > 3 else ''}); "
                "choose another --out"
            )
        if force:
            for p in self._owned():
                shutil.rmtree(p) if p.is_dir() else p.unlink()
            return
        old = json.loads(marker.read_text())
        if _settings_key(old) != _settings_key(self.settings):
            what = [k for k in ("command", "scale", "seed", "renderer")
                    if old.get(k) != self.settings[k]]
            scale = old.get("scale", {}).get("name", "?")
            raise UsageError(
                f"--out {root} holds a {old.get('command')} workspace of scale {scale} with "
                f"another {', '.join(what)}; pass --force to start it over, or choose another "
                "--out"
            )

    def open(self) -> None:
        """Create the directory and its ``workspace.json`` (rewritten: a resumed workspace takes
        this version's wording of the scale)."""
        self.root.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.root / WORKSPACE_JSON, self.settings)

    def flights(self, role: str | None = None) -> tuple[Flight | None, ...]:
        """The flights of each formation (of ``role``); ``(None,)`` without flights."""
        if self.scale.flights is None:
            return (None,)
        return tuple(f for f in self.scale.flights.plan(self.seed)
                     if role is None or f.role == role)

    def levels(self, flight: Flight | None) -> tuple[int, ...]:
        """The noise levels rendered of a flight (the unseen harbour's: ``unseen_levels``)."""
        if flight is not None and flight.role == "unseen":
            return self.scale.flights.unseen_levels
        return NOISE_LEVELS

    def dataset(self, formation: str, noisy: int, flight: Flight | None = None) -> Path:
        """``data/<formation>[-<flight>]`` (clean) or ``...-noisy<k>``; without ``flight``
        the test flight (or the formation's one trajectory)."""
        if flight is None and self.scale.flights is not None:
            flight = self.flights("test")[0]
        name = formation if flight is None else f"{formation}-{flight.name}"
        return self.root / "data" / (name if noisy == 0 else f"{name}-noisy{noisy}")

    def split_data(self, spec: RunSpec) -> dict[str, list[Path]]:
        """A run's datasets per split: ``{"train", "val", "test"}`` -> directories (val and
        test empty without flights: the run splits its datasets by shard)."""
        levels = spec.train_levels
        if self.scale.flights is None:
            return {"train": [self.dataset(spec.formation, k) for k in levels],
                    "val": [], "test": []}
        return {role: [self.dataset(spec.formation, k, f) for f in self.flights(role)
                       for k in levels] for role in ("train", "val", "test")}

    def test_data(self, formation: str, noisy: int, role: str = "test") -> list[Path]:
        """The datasets scored at ``noisy`` cameras (``role`` test or unseen)."""
        return [self.dataset(formation, noisy, f) for f in self.flights(role)]

    @property
    def test_split(self) -> str:
        """The split of :meth:`test_data` that is scored: all of a test flight, or the test
        shards of the one trajectory."""
        return "test" if self.scale.flights is None else "all"

    def run_dir(self, spec: RunSpec) -> Path:
        return self.root / "runs" / spec.name

    def relative(self, doc: Any) -> Any:
        """A copy of the JSON document ``doc`` in which every path inside the workspace is
        relative to it (``runs/pose-mp/best.pt``), so that ``results.json`` names no
        machine's folders and still reads the same when the workspace is moved.

        A path is recognised by its prefix: the root as given (``--out``), absolute or
        resolved; the workspace itself becomes ``.``.
        """
        prefixes = sorted({str(self.root), os.path.abspath(self.root),
                           os.path.realpath(self.root)}, key=len, reverse=True)

        def rewrite(value: Any) -> Any:
            if isinstance(value, Mapping):
                return {k: rewrite(v) for k, v in value.items()}
            if isinstance(value, (list, tuple)):
                return [rewrite(v) for v in value]
            if isinstance(value, (str, os.PathLike)):
                text = os.fspath(value)
                for prefix in prefixes:
                    if text == prefix:
                        return "."
                    if prefix != "." and text.startswith(prefix.rstrip(os.sep) + os.sep):
                        return Path(text[len(prefix.rstrip(os.sep)) + 1:]).as_posix()
                return text if isinstance(value, os.PathLike) else value
            return value

        return rewrite(doc)


def _settings_key(settings: Mapping[str, Any]) -> dict[str, Any]:
    """What must match to resume a workspace: its settings without the scale's ``budget``
    (a description, which may be reworded between versions)."""
    scale = {k: v for k, v in settings.get("scale", {}).items() if k != "budget"}
    return {**settings, "scale": scale}


def check_split(scale: Scale) -> None:
    """Raise if the scale's shards leave no test shard (a programming error in a scale)."""
    from train.data import split_shards

    if scale.flights is not None:
        return  # whole flights are the split
    split = split_shards(scale.num_shards, scale.val_fraction, scale.test_fraction)
    if not split["test"]:
        raise ValueError(f"scale {scale.name}: {scale.num_shards} shards leave no test shard")


# ---------------------------------------------------------------------------------------------
# 4. Datasets


def flight_config(scale: Scale, formation: str, flight: Flight):
    """The :class:`~simgen.formations.FormationConfig` ``formation`` flies ``flight`` with:
    its harbour, its formation's path seed, its stretch of the flight area."""
    return scale.formation_config(formation, flight.harbour_seed,
                                  flight.path_seed_of(formation), flight.area)


def ensure_clean_dataset(ws: Workspace, formation: str, progress: bool,
                         flight: Flight | None = None) -> tuple[Path, bool]:
    """Render a flight's clean dataset (the formation's one trajectory without flights)
    unless it is already there.

    Returns:
        (directory, whether it was rendered now).
    """
    from simgen.render import RenderPlan, render_dataset
    from simgen.render.dataset import rendered

    out = ws.dataset(formation, 0, flight)
    config = ws.scale.formation_config(formation, ws.seed) if flight is None else \
        flight_config(ws.scale, formation, flight)
    scene = {} if flight is None else dict(flight.scene)
    plan = RenderPlan(config, frames_per_shard=ws.scale.frames_per_shard, out=out,
                      renderer=ws.renderer, scene_params=scene)
    if rendered(plan) is not None:
        return out, False
    # resume=True keeps finished shards of an interrupted render and redoes the rest.
    render_dataset(plan, workers=1, resume=True, progress=progress)
    return out, True


def ensure_corrupted_dataset(ws: Workspace, formation: str, noisy: int, progress: bool,
                             flight: Flight | None = None) -> tuple[Path, bool]:
    """Corrupt the first ``noisy`` cameras of a clean dataset (the paper's six corruptions,
    severity uniform in 1..5 per image) unless that is already done.

    Returns:
        (directory, whether it was written now).
    """
    from simgen.corrupt import CorruptSettings

    source, out = ws.dataset(formation, 0, flight), ws.dataset(formation, noisy, flight)
    settings = CorruptSettings(noisy=noisy, seed=ws.seed)
    return ensure_copy(source, out, settings, progress)


def ensure_copy(source: Path, out: Path, settings, progress: bool) -> tuple[Path, bool]:
    """``out``: the copy of ``source`` corrupted with ``settings``, unless simgen says it is
    already complete. Returns (directory, whether it was written now)."""
    from simgen.corrupt import corrupt_dataset
    from simgen.corrupt.dataset import corrupted

    if corrupted(source, out, settings) is not None:
        return out, False
    # force=True: anything here is ours (an interrupted corruption, or a stale copy).
    corrupt_dataset(source, out, settings, workers=1, force=True, progress=progress)
    return out, True


def _dataset_line(ws: Workspace, formation: str, noisy: int, flight: Flight | None) -> str:
    out = ws.dataset(formation, noisy, flight)
    if noisy:
        return f"corrupt {out} (first {noisy} camera(s) noisy)"
    seeds = "" if flight is None else \
        f", harbour seed {flight.harbour_seed}, path seed {flight.path_seed_of(formation)}"
    return f"render {out} ({ws.scale.frames} frames, {ws.scale.height}x{ws.scale.width}{seeds})"


def _ensure_dataset(ws: Workspace, formation: str, noisy: int, flight: Flight | None,
                    progress: bool) -> bool:
    """A flight's clean render (``noisy`` 0) or one noisy copy; whether it was made now."""
    if noisy == 0:
        return ensure_clean_dataset(ws, formation, progress, flight)[1]
    return ensure_corrupted_dataset(ws, formation, noisy, progress, flight)[1]


def _init_dataset_job() -> None:
    """Worker start of ``prepare_datasets(jobs > 1)``: one rasterizer thread (set before the
    first renderer is made) and one OpenCV thread, as simgen's own render and corrupt workers
    have; neither changes a byte (the shards are the same for any ``--workers``)."""
    from simgen.corrupt.dataset import init_worker

    os.environ.setdefault("LP_NUM_THREADS", "1")
    init_worker()


def prepare_datasets(ws: Workspace, formations: Iterable[str], stages: Stages,
                     progress: bool, jobs: int = 1) -> None:
    """Every formation's flights, clean and at each noise level (one stage each).

    With ``jobs > 1`` that many datasets are made at once, each in a spawned process (no
    progress bar; a line marks each start and end); a flight's noisy copies start once its
    clean render is done. The bytes are those of ``jobs = 1``: a dataset depends on its
    settings alone.
    """
    todo = [(formation, k, flight) for formation in formations for flight in ws.flights()
            for k in ws.levels(flight)[:1]]
    if jobs <= 1:
        for formation, _, flight in todo:
            for k in ws.levels(flight):
                stages.begin(_dataset_line(ws, formation, k, flight))
                if not _ensure_dataset(ws, formation, k, flight, progress):
                    stages.say(f"  already {'corrupted' if k else 'rendered'}; kept")
        return
    # The flights without noisy copies (the unseen ones) first: the last jobs are then
    # corruptions of seconds, not a render that runs alone while a core idles.
    todo.sort(key=lambda item: len(ws.levels(item[2])) > 1)

    from simgen.core.parallel import as_jobs_free, process_pool

    with process_pool(jobs, _init_dataset_job) as pool:
        def submit(item: tuple[str, int, Flight | None]):
            stages.begin(f"{_dataset_line(ws, *item)} (job started)")
            return pool.submit(_ensure_dataset, ws, *item, False)

        for (formation, k, flight), made in as_jobs_free(todo, jobs, submit):
            done = "done" if made else f"already {'corrupted' if k else 'rendered'}; kept"
            stages.say(f"  [{stages.clock()}] {ws.dataset(formation, k, flight).name} {done}")
            if k == 0:  # its noisy copies next, before the next flight's render
                todo[:0] = [(formation, j, flight) for j in ws.levels(flight)[1:]]


def dataset_stages(ws: Workspace, formations: Iterable[str]) -> int:
    """How many stages :func:`prepare_datasets` prints."""
    return sum(len(ws.levels(f)) for _ in formations for f in ws.flights())
