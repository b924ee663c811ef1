"""simgen's core: the dataset contract and the machinery every command shares.

Nothing here imports a command (render, corrupt, train, ...) or MuJoCo; the commands build on
it. What each module holds:

- :mod:`~simgen.core.conventions`: frames, intrinsics, depth and the class table;
- :mod:`~simgen.core.schema`: the datasets and attributes of a shard, as data;
- :mod:`~simgen.core.shards`: writing and reading shards and ``dataset.json``;
- :mod:`~simgen.core.files`: atomic writes, partial files, output checks;
- :mod:`~simgen.core.job`: one dataset folder made by one writer (locks, ``--resume``);
- :mod:`~simgen.core.flags`: settings that carry their flags and bounds;
- :mod:`~simgen.core.selection`: ``--frames A:B``, ``--cameras``, train/val/test splits;
- :mod:`~simgen.core.output`: ``--quiet`` and ``--json``;
- :mod:`~simgen.core.errors`: the errors a command answers with one line;
- :mod:`~simgen.core.parallel`: jobs submitted as workers free up;
- :mod:`~simgen.core.palette`: the fixed colours of classes and object ids;
- :mod:`~simgen.core.checks`: dataset checks, the quick gate and the full audit.
"""
