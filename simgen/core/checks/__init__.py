"""Dataset checks, at two depths from one set of rules.

- :mod:`~simgen.core.checks.gate`: the quick gate every reader runs before it reads a byte
  (``check_dataset``: a few milliseconds a shard; ``verify=True`` adds every sha256);
- :mod:`~simgen.core.checks.audit`: the full audit that ``simgen info`` prints, which reads
  every value;
- :mod:`~simgen.core.checks.rules`: the checks both share (``dataset.json``'s keys, shard
  entries, HDF5 structure, values) and their limits.
"""
