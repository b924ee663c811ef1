"""How big a workspace is (:class:`Scale`), which flights it renders (:class:`Flights`), what
it trains (:class:`RunSpec`), and what that costs (:func:`estimate_seconds`).

Every model of a workspace gets the same number of optimiser steps; ``baseline`` trains on
the clean dataset, every other model on all noise levels together (Sec. V-B).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

#: Numbers of noisy cameras of the paper's Industrial datasets (the first N cameras perturbed).
NOISE_LEVELS: tuple[int, ...] = (0, 1, 2)
#: The paper's dataset names (Sec. V-A) of simgen's formations.
DATASET_LABELS: dict[str, str] = {
    "pose": "Industrial-pose", "circle": "Industrial-circle", "rotation": "Industrial-rotation",
}
#: The unseen harbour's seed is the workspace seed plus this: a layout no model trained on.
UNSEEN_HARBOUR_OFFSET = 1000
#: The split of each flight role (``unseen`` flights are test flights over another harbour).
ROLES: tuple[str, ...] = ("train", "val", "test", "unseen")
#: The unseen harbour's structure (:class:`~simgen.harbour.SceneConfig` settings beside its
#: seed): a longer terminal of 3 x 5 blocks instead of 4 x 2, its yard set 18 m back from the
#: quay road, so its road grid, blocks and terminal buildings lie elsewhere (road-mask IoU
#: 0.16 against the home harbour's, tests/test_lab_split.py).
UNSEEN_SCENE: tuple[tuple[str, float], ...] = (
    ("yard_length", 520.0), ("block_rows", 3), ("block_columns", 5), ("yard_setback", 18.0))
#: Each formation's paths: its flights' path seeds plus this, so circle and rotation (same
#: ring radius) fly paths of their own instead of one centre path with another yaw.
FORMATION_PATH_OFFSET: dict[str, int] = {"pose": 0, "circle": 100, "rotation": 200}


@dataclass(frozen=True)
class Flight:
    """One trajectory of a formation: its role in the split, harbour and path seeds.

    Attributes:
        role: ``train | val | test | unseen``.
        index: the flight's number within its role.
        harbour_seed: seed of the harbour layout (``FormationConfig.seed``).
        path_seed: seed of the path (``FormationConfig.path_seed``), before the formation's
            :data:`FORMATION_PATH_OFFSET` (:meth:`path_seed_of`).
        area: the stretch of the flight area it flies (``FormationConfig.area``; None: all).
        scene: the harbour's settings beside its seed (``SceneConfig``), as (name, value).
        own_paths: each formation flies its own path (:meth:`path_seed_of`).
    """

    role: str
    index: int
    harbour_seed: int
    path_seed: int
    area: tuple[float, float] | None = None
    scene: tuple[tuple[str, float], ...] = ()
    own_paths: bool = False

    @property
    def name(self) -> str:
        return f"{self.role}{self.index}"

    def path_seed_of(self, formation: str) -> int:
        """The path seed ``formation`` flies this flight with."""
        return self.path_seed + (FORMATION_PATH_OFFSET[formation] if self.own_paths else 0)


@dataclass(frozen=True)
class Flights:
    """How many trajectories of each formation a workspace renders, per split.

    Splits fall between trajectories, never inside one: ``train`` flights train (every frame),
    the ``val`` flight picks ``best.pt``, the ``test`` flight is scored; all fly different
    paths over the same harbour, the training flights over the stretch ``train_area`` of its
    flight area, the validation and test flights over ``held_out_area`` (ground no training
    camera saw: :mod:`lab.split` measures it). ``unseen`` flights fly over another harbour
    (seed + 1000, of the structure ``unseen_scene``) and are scored only, at the noise levels
    ``unseen_levels``. With ``own_paths`` each formation flies paths of its own.
    """

    train: int = 2
    val: int = 1
    test: int = 1
    unseen: int = 1
    unseen_levels: tuple[int, ...] = (0,)
    train_area: tuple[float, float] | None = (0.0, 0.35)
    held_out_area: tuple[float, float] | None = (0.65, 1.0)
    own_paths: bool = True
    unseen_scene: tuple[tuple[str, float], ...] = UNSEEN_SCENE

    def __post_init__(self) -> None:
        if self.train < 1 or self.test < 1 or min(self.val, self.unseen) < 0:
            raise ValueError(f"flights {self}: need a train and a test flight")

    def plan(self, seed: int) -> tuple[Flight, ...]:
        """Every flight of a workspace of ``seed``: path seeds ``seed, seed + 1, ...`` over the
        home harbour (train first, then val, test), and the unseen harbour's own path."""
        out, path = [], seed
        for role in ("train", "val", "test"):
            area = self.train_area if role == "train" else self.held_out_area
            for i in range(getattr(self, role)):
                out.append(Flight(role, i, seed, path, area, own_paths=self.own_paths))
                path += 1
        unseen = seed + UNSEEN_HARBOUR_OFFSET
        out += [Flight("unseen", i, unseen, unseen + i, scene=self.unseen_scene,
                       own_paths=self.own_paths) for i in range(self.unseen)]
        return tuple(out)


#: The flight plan of simgen 0.2.0 and before: every flight over all of the flight area, circle and
#: rotation on one centre path, the unseen harbour the home harbour's structure (kept to show
#: that it fails the held-out test, tests/test_lab_split.py).
SHARED_GROUND = Flights(train_area=None, held_out_area=None, own_paths=False, unseen_scene=())


@dataclass(frozen=True)
class Scale:
    """Sizes of one workspace: the data rendered and the networks trained on it.

    Every model of a workspace gets the same number of optimiser steps, ``steps`` (rounded up
    to whole epochs), so ``baseline`` (trained on the clean third of the data) and the
    message-passing models (trained on all three noise levels) get equal compute; an epoch is
    one pass over a run's training split, or ``steps_per_epoch`` steps of it when that is
    fewer, and ends with a validation pass that picks ``best.pt``.

    Args:
        name: ``tiny``, ``quick``, ... (names the default output directory).
        frames: frames per formation (one trajectory).
        frames_per_shard: frames per shard; the train/val/test split is by shard.
        height, width: rendered image size (``simgen corrupt`` needs at least 32x32).
        resize: (H, W) the networks see; None = the rendered size.
        width_mult: MobileNetV2 width multiplier.
        feature_channels: node feature channels C (None = MobileNetV2's 1280).
        decoder_channels: widths of the decoder's 5 stages.
        film_hidden: hidden width of mp-pose's FiLM network.
        steps: optimiser steps of every run.
        steps_per_epoch: cap on the steps of one epoch (None = a whole pass).
        batch_size: frames (all robots) per step.
        lr: Adam learning rate (the peak of the schedule).
        lr_schedule, warmup_steps: the learning rate over the run (``train --schedule``); a
            cosine decay after a linear warm-up lets a fixed budget of steps end converged.
        select: the validation figure that picks ``best.pt``: mIoU, because on these small
            runs the validation loss bottoms early (its depth term) while mIoU keeps rising
            and Abs Rel stays flat (the demo: epoch 20 of 60 by loss, mIoU 0.115 then 0.155).
        val_fraction, test_fraction: shares of shards held out (validation picks best.pt);
            used only without ``flights``.
        flights: the trajectories of each formation and their split (``frames`` each);
            None = one trajectory split by shard (the demo).
        seeds: training seeds of the seed-spread runs (workspace seed + 0, 1, ...).
        decoder: the trainer's ``decoder`` setting of every run (None = the trainer's
            default).
        warm_start: optimiser steps of the shared warm start (:mod:`lab.warm`), a
            ``baseline`` on every formation's clean training flights that every run starts
            from; 0 = none (every run starts from random weights).
        warm_start_parts: what a run takes from the warm start (``train --init-parts``):
            ``encoder+decoder`` (message passing starts fresh), or ``encoder``. A run of
            another decoder than the scale's (the decoder ablation) takes the encoder only.
        message_init: the trainer's ``message_init`` of every run: ``identity`` (each
            message-passing level a residual through a 1x1 convolution from zero, so a run
            that takes the warm start's decoder starts where the baseline does: no clean-data
            tax from the start)
            or ``paper`` (eq. 9 as written, the runs of simgen 0.2.0 and before).
        budget: the wall time this scale is sized for, in words (printed at the start).
    """

    name: str
    frames: int
    frames_per_shard: int
    height: int
    width: int
    resize: tuple[int, int] | None
    width_mult: float
    feature_channels: int | None
    decoder_channels: tuple[int, ...]
    film_hidden: int
    steps: int
    steps_per_epoch: int | None
    batch_size: int
    lr: float = 2e-4
    lr_schedule: str = "cosine"
    warmup_steps: int = 50
    select: str = "val_miou"
    val_fraction: float = 0.2
    test_fraction: float = 0.2
    flights: Flights | None = None
    seeds: int = 1
    decoder: str | None = None
    warm_start: int = 0
    warm_start_parts: str = "encoder+decoder"
    message_init: str = "identity"
    budget: str = ""

    def __post_init__(self) -> None:
        if self.frames < self.frames_per_shard or self.frames_per_shard < 1:
            raise ValueError(f"scale {self.name}: frames {self.frames} < frames_per_shard "
                             f"{self.frames_per_shard}")

    @property
    def num_shards(self) -> int:
        return -(-self.frames // self.frames_per_shard)

    def dataset_train_frames(self) -> int:
        """Training frames one dataset of a run contributes: every frame of a training flight
        (a run trains on each flight at each of its noise levels, one dataset apiece), or
        without flights the dataset's training split (by shard, as in training)."""
        from train.data import split_shards

        if self.flights is not None:
            return self.frames
        split = split_shards(self.num_shards, self.val_fraction, self.test_fraction)
        return sum(min(self.frames_per_shard, self.frames - i * self.frames_per_shard)
                   for i in split["train"])

    def schedule(self, datasets: int, steps: int | None = None) -> tuple[int, int]:
        """(epochs, steps per epoch) that give ``steps`` (default :attr:`steps`) steps on
        ``datasets`` training datasets (a run's ``data``: its flights x its noise levels)."""
        batches = -(-self.dataset_train_frames() * datasets // self.batch_size)
        per_epoch = min(batches, self.steps_per_epoch or batches)
        return -(-(steps or self.steps) // per_epoch), per_epoch

    def formation_config(self, formation: str, seed: int, path_seed: int | None = None,
                         area: tuple[float, float] | None = None):
        """The :class:`~simgen.formations.FormationConfig` of one trajectory: harbour ``seed``,
        path ``path_seed`` (None = the harbour's seed), over the stretch ``area``."""
        from simgen.formations import FormationConfig

        return FormationConfig(formation=formation, frames=self.frames, height=self.height,
                               width=self.width, seed=seed,
                               path_seed=None if path_seed == seed else path_seed, area=area)

    def train_config(self, data: Sequence[Path], model: str, out: Path, seed: int,
                     device: str, progress: bool, encoder_weights: str | None = None,
                     val_data: Sequence[Path] = (), test_data: Sequence[Path] = (),
                     decoder: str | None = None, init: str | None = None,
                     steps: int | None = None):
        """The :class:`~train.config.TrainConfig` of one run (task ``both``: one network
        predicts depth and segmentation, as each row of the paper's tables reports both).

        ``val_data`` / ``test_data`` make the split explicit (other flights); ``decoder``
        (default the scale's) is passed through as the trainer's ``decoder`` setting; ``init``
        is the warm start's checkpoint, of which the run takes :attr:`warm_start_parts` (the
        encoder only with another decoder than the scale's); ``steps`` overrides
        :attr:`steps`.
        """
        from train.config import TrainConfig

        steps = steps or self.steps
        epochs, per_epoch = self.schedule(len(data), steps)
        same_decoder = (decoder or self.decoder) == self.decoder
        parts = self.warm_start_parts if init is not None and same_decoder else None
        # None: the trainer's default (its decoder; the encoder only of the warm start)
        extra = {k: v for k, v in {"decoder": decoder or self.decoder, "init_parts": parts}.items()
                 if v is not None}
        return TrainConfig(
            data=tuple(str(d) for d in data), model=model, task="both", out=str(out),
            epochs=epochs, batch_size=self.batch_size, lr=self.lr, seed=seed,
            schedule=self.lr_schedule, warmup_steps=min(self.warmup_steps, steps // 4),
            select=self.select,
            device=device, width_mult=self.width_mult, feature_channels=self.feature_channels,
            encoder_weights=encoder_weights, decoder_channels=self.decoder_channels,
            film_hidden=self.film_hidden, resize=self.resize, val_fraction=self.val_fraction,
            test_fraction=self.test_fraction, steps_per_epoch=per_epoch,
            progress=progress, val_data=tuple(map(str, val_data)),
            test_data=tuple(map(str, test_data)), init=None if init is None else str(init),
            message_init=self.message_init, **extra,
        )

    def to_json(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self)))

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> Scale:
        """The scale :meth:`to_json` wrote (``results.json``'s ``scale``); fields a later
        simgen added take their defaults."""
        def pairs(v: Any) -> tuple:
            return tuple(tuple(x) for x in v)

        def maybe_tuple(v: Any) -> tuple | None:
            return None if v is None else tuple(v)

        known = {f.name for f in fields(cls)}
        args = {k: v for k, v in obj.items() if k in known}
        args["resize"] = maybe_tuple(args.get("resize"))
        args["decoder_channels"] = tuple(args["decoder_channels"])
        flights = args.get("flights")
        if flights is not None:
            names = {f.name for f in fields(Flights)}
            f = {k: v for k, v in flights.items() if k in names}
            f.update({k: maybe_tuple(f[k]) for k in ("unseen_levels", "train_area",
                                                     "held_out_area") if k in f})
            if "unseen_scene" in f:
                f["unseen_scene"] = pairs(f["unseen_scene"])
            args["flights"] = Flights(**f)
        return cls(**args)


#: Seconds per command, for the tests: 2 one-frame shards (train / test) of 32x40 images (the
#: smallest ``simgen corrupt`` takes), a tiny network, one optimiser step.
TINY = Scale(
    name="tiny", frames=2, frames_per_shard=1, height=32, width=40, resize=None,
    width_mult=0.25, feature_channels=16, decoder_channels=(8, 8, 8, 8, 8), film_hidden=8,
    steps=1, steps_per_epoch=1, batch_size=1, lr=1e-3, val_fraction=0.0, test_fraction=0.5,
    budget="seconds",
)


@dataclass(frozen=True)
class RunSpec:
    """One training run: a model trained on one formation's data, a row of a table (or of the
    seed spread or the decoder ablation beside them).

    ``baseline`` is trained on the clean dataset only; every other model on all noise levels
    together (the paper's protocol, Sec. V-B). Both are tested at every noise level.

    Attributes:
        formation, model: the row.
        seed: added to the workspace seed for training (0 = the table's run).
        decoder: the trainer's decoder for this run (None = the scale's).
        noise: trained on every noise level (True) or on clean data only (False) against the
            protocol's choice for the model (None): the 2 x 2 control's other cells.
    """

    formation: str
    model: str
    seed: int = 0
    decoder: str | None = None
    noise: bool | None = None

    @property
    def name(self) -> str:
        seed = f"-seed{self.seed}" if self.seed else ""
        decoder = f"-{self.decoder}-decoder" if self.decoder else ""
        noise = "" if self.noise is None else "-noise-trained" if self.noise else "-clean-trained"
        return f"{self.formation}-{self.model}{noise}{seed}{decoder}"

    @property
    def in_tables(self) -> bool:
        """A row of Tables I and II (the first seed, the scale's decoder, the protocol's
        training data)."""
        return self.seed == 0 and self.decoder is None and self.noise is None

    @property
    def trained_on_noise(self) -> bool:
        """Whether it trains on every noise level (the protocol: every model but the
        baseline)."""
        return self.model != "baseline" if self.noise is None else self.noise

    @property
    def train_levels(self) -> tuple[int, ...]:
        return NOISE_LEVELS if self.trained_on_noise else (0,)


# ---------------------------------------------------------------------------------------------
# What a workspace costs

#: Measured for the cpu scale's sizes (128x160, MobileNetV2 width 0.5, C = 256, batch 4) on a
#: 2-core x86_64 VM, two jobs of one torch thread, from the committed default-scale run
#: at look revision 6 (results/avx2-dispatch/paper-cpu-rev6.json, 2026-12-24, 60.1 min, nothing
#: else running):
#: seconds of one optimiser step of one run while another trains beside it, its validation
#: passes included (4,973 s of training summed over the 27 runs for their 9,720 steps), ...
STEP_SECONDS = 0.51
#: ... seconds per clean frame rendered with Filament, its two corrupted copies included, one
#: dataset at a time (the default-scale runs of 2026-12-22: 10.0 and 11.1 min for 15 flights
#: of 80 frames, 39 datasets; 2026-12-24, two at a time: 6.6 min), ...
RENDER_SECONDS_PER_FRAME = 0.5
#: ... ``--jobs 2`` makes the datasets 1.32x sooner on 2 cores (bench/jobs.py, 2026-12-22: one
#: formation's 13 datasets of 80 frames in 327 s one at a time, 248 s two at a time), ...
DATASET_JOBS_SPEEDUP = 1.32
#: ... and seconds per frame evaluated while another run trains or evaluates beside it (375 s
#: summed over the 27 runs for their 8,640 frames: 4 passes of 80 frames each).
EVALUATE_SECONDS_PER_FRAME = 0.043
#: ``--jobs 2`` on 2 cores finishes 1.22x sooner than one run at a time with two threads
#: (bench/jobs.py, docs/paper.md "The cost model").
JOBS_SPEEDUP = 1.22


def estimate_seconds(scale: Scale, runs: Sequence[RunSpec], formations: int,
                     jobs: int = 2, failure_evaluations: int = 0,
                     step_seconds: float = STEP_SECONDS,
                     dataset_jobs: int | None = None) -> dict[str, float]:
    """Wall seconds a workspace should take on the 2-core CPU the costs above were measured
    on: steps x :data:`STEP_SECONDS` / 2 (two runs side by side; x :data:`JOBS_SPEEDUP` with
    ``jobs = 1``), frames rendered x :data:`RENDER_SECONDS_PER_FRAME` (/
    :data:`DATASET_JOBS_SPEEDUP` with two or more jobs), frames evaluated x
    :data:`EVALUATE_SECONDS_PER_FRAME`. Other image sizes and batches scale by pixels; the
    network's width is not modelled, so the figure holds for the cpu scale's network. It does
    not hold for small scales: the quick scale (96 x 128, batch 2) took 30.5 min against its
    20 min (2026-12-22: 0.35-0.47 s a step against 0.14, a small batch's fixed costs; datasets
    5.4 min against 2.3, each flight's model build and per-shard renderers).

    Args:
        scale: the sizes.
        runs: every training run.
        formations: formations rendered.
        jobs: ``--jobs``.
        failure_evaluations: (model, failed cameras) test passes on a failure dataset.
        step_seconds: the cost of a step (default :data:`STEP_SECONDS`).
        dataset_jobs: datasets made at once (default ``jobs``; the committed runs of
            2026-12-22 and before made them one at a time whatever ``--jobs``).

    Returns:
        ``{"render", "train", "evaluate", "total"}`` in seconds.
    """
    pixels = scale.height * scale.width / (128 * 160)  # per frame, against the measured size
    parallel = 2.0 if jobs >= 2 else 2.0 / JOBS_SPEEDUP  # runs' worth of work per second
    flights = scale.flights or Flights(train=1, val=0, test=1, unseen=0)
    n_flights = 1 if scale.flights is None else \
        flights.train + flights.val + flights.test + flights.unseen
    render = scale.frames * n_flights * formations * RENDER_SECONDS_PER_FRAME * pixels
    if (jobs if dataset_jobs is None else dataset_jobs) >= 2:
        render /= DATASET_JOBS_SPEEDUP
    step = step_seconds * pixels * scale.batch_size / 4
    # Each run's steps as its schedule rounds them up to whole epochs (its datasets: its
    # training flights x its noise levels); the warm start (every formation's clean training
    # flights) trains alone on both cores: half a step, less the two threads' loss.
    train_flights = flights.train if scale.flights else 1
    steps = sum(math.prod(scale.schedule(train_flights * len(spec.train_levels)))
                for spec in runs)
    warm = math.prod(scale.schedule(train_flights * formations, scale.warm_start)) \
        if scale.warm_start else 0
    train = steps * step / parallel + warm * step * JOBS_SPEEDUP / 2.0
    test_frames = scale.frames * (flights.test if scale.flights else scale.test_fraction)
    per_run = test_frames * len(NOISE_LEVELS) \
        + scale.frames * flights.unseen * len(flights.unseen_levels)
    evaluate = (len(runs) * per_run / parallel + failure_evaluations * test_frames) \
        * EVALUATE_SECONDS_PER_FRAME * pixels
    return {"render": render, "train": train, "evaluate": evaluate,
            "total": render + train + evaluate}
