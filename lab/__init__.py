"""The lab: experiments above the generator and the trainer (``simgen demo``, ``experiment``).

Imports run one way: :mod:`simgen` (the generator) <- :mod:`train` (the trainer) <- ``lab``.
The paper's protocol (Zhou et al., RA-L 2022, Sec. V-B) over a workspace directory:

1. **Datasets** (:mod:`lab.workspace`): for each formation and flight (:class:`~lab.scale.Flights`:
   training, validation and test paths over one harbour, a flight over an unseen harbour),
   render the clean dataset and corrupt its first 1 and 2 cameras with the paper's six
   corruptions, into ``<out>/data/<formation>-<flight>[-noisy<k>]`` (the demo: one trajectory,
   ``<out>/data/<formation>[-noisy<k>]``, split by shard).
2. **Warm start** (:mod:`lab.warm`, where the scale has one): one ``baseline`` trained on
   every formation's clean training flights, into ``<out>/runs/warm-start/``; every run starts
   its encoder from it (``simgen train --init``).
3. **Runs** (:mod:`lab.runs`): train each :class:`~lab.scale.RunSpec` on its training flights
   (validated on the validation flight) and evaluate its ``best.pt`` on the test flight at each
   noise level and on the unseen harbour, into ``<out>/runs/<name>/``.
4. **Tables and figures** (:mod:`lab.report`, :mod:`lab.tables`, :mod:`lab.spread`,
   :mod:`lab.claims`, :mod:`lab.figures`): Markdown tables in the paper's layout, the seed
   spread and decoder ablation, the claims with their verdicts, a chart of every metric over
   the number of noisy cameras, learning curves, the qualitative rows of the demo's report;
   :mod:`lab.provenance` records what made the numbers.

Resuming: every finished step leaves a marker written atomically; running the same command
again skips what is finished, continues an interrupted training from its ``last.pt`` and
redoes only the rest. ``<out>/workspace.json`` records the command and scale; a workspace made
at another scale is refused unless ``--force``, which deletes what an earlier run wrote there
(only that) and starts over.
"""
