"""The step's cost with the chambers' rows against without them, in one run.

    python benchmarks/chambers.py [--modules 3] [--components 32] [--steps 2000] [--warmup 200] [--out FILE.json]

Two ``qp`` loops run benchmarks/run.py's scenario (a body 60 % inside the patient following a
smooth tip command) with their steps interleaved, the first turning round, so that a noisy
machine slows both alike: ``qp_chambers`` on the STIFF-FLOP chain with its three chambers a
module (models/stiff-flop-3.yaml: their strain ranges, 2 n exact rows a module,
in the hard level: flexopt.control.limits.chambers) and ``qp`` on the same chain without its
actuation block (the bending polygons, 16 rows a module). Both step functions are compiled (or loaded) before the clock starts. Writes JSON
(default benchmarks/chambers.json): each loop's step time (median, p99, us), the ratio of medians
``ratio_chambers_box_median`` and whether it meets the goal (<= 1.2).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run  # noqa: E402
from command import command_line  # noqa: E402

#: The largest ratio of the medians (chambers against the polygons) the rows may cost.
GOAL_RATIO = 1.2


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modules", type=int, default=3, help="modules of the chain")
    parser.add_argument("--components", type=int, default=32, help="mixture components")
    parser.add_argument("--steps", type=int, default=2000, help="timed steps of each loop")
    parser.add_argument("--warmup", type=int, default=200, help="untimed steps before them")
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("chambers.json"))
    args = parser.parse_args(argv)
    result = run.bench_size(args.modules, args.components, args.warmup, args.steps, ("qp_chambers", "qp"))
    ratio = result["ratio_chambers_box_median"]
    out = {"command": command_line(argv), "machine": run.machine(), "goal_ratio": GOAL_RATIO,
           "goal_met": ratio <= GOAL_RATIO, **result}
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    for name, label in (("qp_chambers", "chambers"), ("qp", "polygons")):
        total = result[name]["total"]
        print(f"{label:9s} median {total['median_us']:6.0f} us, p99 {total['p99_us']:6.0f} us, "
              f"statuses {result[name]['status']}")
    print(f"ratio of medians {ratio:.3f} (goal <= {GOAL_RATIO}); compilations while timing "
          f"{result['compilations_while_timing']}; written {args.out}")
    return out


if __name__ == "__main__":
    main()
