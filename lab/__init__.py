"""The lab: experiments above the generator and the trainer (``simgen demo``, ``experiment``).

Imports run one way: :mod:`simgen` (the generator) <- :mod:`train` (the trainer) <- ``lab``.
The paper's protocol (Zhou et al., RA-L 2022, Sec. V-B) over a workspace directory:

1. **Datasets** (:mod:`lab.workspace`): for each formation, render the clean dataset and
   corrupt its first 1 and 2 cameras with the paper's six corruptions, into
   ``<out>/data/<formation>[-noisy<k>]``.
2. **Runs** (:mod:`lab.runs`): train each :class:`~lab.scale.RunSpec` and evaluate its
   ``best.pt`` on the test split of each noise level, into ``<out>/runs/<formation>-<model>/``.
3. **Tables and figures** (:mod:`lab.tables`, :mod:`lab.figures`): Markdown tables in the
   paper's layout, a chart of every metric over the number of noisy cameras, learning curves,
   and the qualitative rows of the demo's report.

Resuming: every finished step leaves a marker written atomically; running the same command
again skips what is finished, continues an interrupted training from its ``last.pt`` and
redoes only the rest. ``<out>/workspace.json`` records the command and scale; a workspace made
at another scale is refused unless ``--force``, which deletes what an earlier run wrote there
(only that) and starts over.
"""
