"""The step time of this checkout against another revision, in one run on the same machine.

    python benchmarks/ab.py [--base REV] [--rounds N] [--steps N] [--out FILE.json]

A temporary git worktree of REV (default: the parent commit) is made beside this one; then each
round runs the reference-size loops of benchmarks/run.py (qp and pinv interleaved, M = 3,
K = 32) once with this checkout's flexopt and once with REV's, alternating which goes first, in
fresh processes, so that both see the same machine load. The benchmark code (scenario, timing)
is this checkout's for both: only the library differs. Reports the median over rounds of each
side's per-round median step time, and their ratio.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

_CHILD = """
import json, sys
sys.path.insert(0, {bench!r})
import flexopt, run
r = run.bench_size(3, 32, {warmup}, {steps}, ("qp", "pinv"))
print(json.dumps({{"file": flexopt.__file__, "qp": r["qp"]["total"]["median_us"],
                   "pinv": r["pinv"]["total"]["median_us"]}}))
"""


def measure(tree: Path, warmup: int, steps: int) -> dict:
    """One reference-size run with the flexopt of ``tree``, in a fresh process."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    code = _CHILD.format(bench=str(tree / "benchmarks"), warmup=warmup, steps=steps)
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=str(tree), check=True,
                         capture_output=True, text=True).stdout
    result = json.loads(out.strip().splitlines()[-1])
    assert Path(result["file"]).resolve().is_relative_to(tree.resolve()), result["file"]
    return result


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="HEAD~1", help="the revision to compare with")
    parser.add_argument("--rounds", type=int, default=5, help="runs of each side")
    parser.add_argument("--steps", type=int, default=1500, help="timed steps per run")
    parser.add_argument("--warmup", type=int, default=200, help="untimed steps before them")
    parser.add_argument("--out", type=Path, help="write the results as JSON to this file")
    args = parser.parse_args(argv)
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", args.base], check=True, capture_output=True,
                         text=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="flexopt-compare-") as tmp:
        base_tree = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base_tree), rev],
                       check=True, capture_output=True)
        try:
            rounds = {"this": [], "base": []}
            for i in range(args.rounds):
                order = [("this", ROOT), ("base", base_tree)]
                for side, tree in order if i % 2 == 0 else order[::-1]:
                    rounds[side].append(measure(tree, args.warmup, args.steps))
                    print(f"round {i + 1} {side}: qp {rounds[side][-1]['qp']:.0f} us", file=sys.stderr, flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base_tree)],
                           capture_output=True)
    summary = {side: {name: float(np.median([r[name] for r in runs])) for name in ("qp", "pinv")}
               for side, runs in rounds.items()}
    out = {"base": rev, "rounds": rounds, "median_of_medians_us": summary,
           "qp_ratio_this_over_base": summary["this"]["qp"] / summary["base"]["qp"],
           "pinv_ratio_this_over_base": summary["this"]["pinv"] / summary["base"]["pinv"],
           "settings": {"steps": args.steps, "warmup": args.warmup, "modules": 3, "components": 32}}
    print(f"qp median: this {summary['this']['qp']:.0f} us, base {rev[:8]} {summary['base']['qp']:.0f} us "
          f"(ratio {out['qp_ratio_this_over_base']:.2f}); pinv: this {summary['this']['pinv']:.0f} us, "
          f"base {summary['base']['pinv']:.0f} us (ratio {out['pinv_ratio_this_over_base']:.2f})")
    if args.out:
        args.out.write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
