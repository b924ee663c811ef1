"""The host-to-host spread of two runs of one ``simgen experiment`` command.

Give it the ``results.json`` of the same command run on two hosts (or in two environments
that stand for two hosts: ``docs/determinism.md``); it prints, per metric, the root mean
square and the largest difference of each test figure over the runs and columns (0, 1 and 2
noisy cameras, the unseen harbour) both hold, then the figures as one JSON object on its last
line. The rms is what ``lab/stats.py``'s ``HOST_SPREADS`` holds for the scale::

    python scripts/host_spread.py results/paper-quick/results.json \\
        results/second-host/quick-results.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lab.stats import measure_host_spread  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("a", type=Path, help="results.json of one host")
    parser.add_argument("b", type=Path, help="results.json of the other")
    args = parser.parse_args(argv)
    docs = []
    for path in (args.a, args.b):
        try:
            docs.append(json.loads(path.read_text()))
        except (OSError, ValueError) as e:
            print(f"error: {path}: cannot read it as JSON ({e}); give the results.json of a "
                  "simgen experiment", file=sys.stderr)
            return 2
    scales = [d.get("scale", {}).get("name") if isinstance(d.get("scale"), dict) else None
              for d in docs]
    try:
        spread = measure_host_spread(*docs)
    except (KeyError, TypeError, ValueError) as e:
        print(f"error: {args.a} and {args.b}: no spread to measure ({e}); give two "
              "results.json of one command", file=sys.stderr)
        return 2
    print(f"{args.a} against {args.b} (scale {scales[0] or '?'} / {scales[1] or '?'}):")
    for metric, s in spread.items():
        print(f"  {metric:8s} rms {s['rms']:.4f}  max {s['max']:.4f}  over {s['figures']} "
              f"figures of {s['runs']} runs")
    print(json.dumps({m: round(s["rms"], 4) for m, s in spread.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
