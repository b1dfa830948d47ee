"""Latency of the controller over DDS: flexopt node and flexopt robot-sim --realtime on a problem.

    python benchmarks/node_latency.py [--problem insertion] [--domain 150] [--out benchmarks/node_latency.json]

The node (qp, the robot's default settings) and the simulated robot run as two processes on this
machine, over flexopt's loopback Cyclone DDS configuration. The robot publishes its state and
tip command every dt on the wall clock; the latency of a step is the time from the state's
stamp to the arrival of the node's command of that stamp (the DDS link both ways and the
controller's step). Writes JSON: median, p99 and max (ms), the periods the command came late
or the link was lost, the run's step times (the controller alone) and the machine's load
average, since the figures are those of a machine shared with whatever else runs.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from command import command_line  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", default="insertion")
    parser.add_argument("--domain", type=int, default=150)
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "node_latency.json"))
    args = parser.parse_args()
    env = {k: v for k, v in os.environ.items() if k != "CYCLONEDDS_URI"}
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        node_log = Path(tmp) / "node.log"
        node = subprocess.Popen([sys.executable, "-m", "flexopt", "node", "stiff-flop-2", "--domain", str(args.domain)],
                                stdout=open(node_log, "w"), stderr=subprocess.STDOUT, env=env, cwd=ROOT)
        try:
            sim = subprocess.run([sys.executable, "-m", "flexopt", "robot-sim", args.problem, "--domain",
                                  str(args.domain), "--out", f"{tmp}/out", "--realtime"],
                                 capture_output=True, text=True, env=env, cwd=ROOT, timeout=900)
        finally:
            node.terminate()
            node.wait(60)
        if sim.returncode:
            raise SystemExit(f"robot-sim failed:\n{sim.stderr}\nnode:\n{node_log.read_text()}")
        metrics = json.loads((Path(tmp) / "out" / "metrics.json").read_text())
    link = metrics["link"]
    result = {
        "command": command_line(),
        "machine": {"nproc": os.cpu_count(), "cpu": platform.processor() or platform.machine(),
                    "python": platform.python_version(), "load_average_before": load_before,
                    "load_average_after": os.getloadavg()},
        "problem": args.problem, "steps": metrics["steps"],
        "latency_ms": link["latency_ms"], "answered_steps": link["answered_steps"],
        "command_late_steps": link.get("command_late", 0), "link_lost_steps": link.get("link_lost", 0),
        "step_time_ms": metrics["step_time_ms"],
    }
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    lat = result["latency_ms"]
    print(f"{args.problem}: latency median {lat['median']:.2f} ms, p99 {lat['p99']:.2f} ms, max {lat['max']:.2f} ms; "
          f"late {result['command_late_steps']}, link_lost {result['link_lost_steps']} of {result['steps']} steps "
          f"(load average {load_before[0]:.1f})")


if __name__ == "__main__":
    main()
