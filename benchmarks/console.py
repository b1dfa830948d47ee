"""How long ``flexopt console PROBLEM --port P`` takes to serve: from the command's start to
the line that gives the URL, and to the first HTTP answer of the page on 127.0.0.1, over a few
starts with the compiled steps in the disk cache (every start after the first), and one start
with an empty cache (``cold``: the first start on a machine, which compiles them).

    python benchmarks/console.py [--problem insertion] [--starts 3] [--out benchmarks/console.json]
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from command import command_line
from flexopt.console.server import free_port

HERE = Path(__file__).resolve().parent
#: The longest wait for one start (s): far beyond the 20 s the console promises.
TIMEOUT = 120.0


def one_start(problem: str, cache: str | None = None) -> dict[str, float]:
    """Start the console (with its compiled steps cached in ``cache``, default the user's),
    time its URL line and the page's first answer, stop it (SIGINT)."""
    port = free_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1", **({"XDG_CACHE_HOME": cache} if cache else {})}
    flexopt = Path(sys.executable).with_name("flexopt")
    started = time.monotonic()
    proc = subprocess.Popen([str(flexopt), "console", problem, "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    try:
        url_s = None
        for line in proc.stdout:
            if line.startswith("flexopt console: http://"):
                url_s = time.monotonic() - started
                break
            if time.monotonic() - started > TIMEOUT:
                break
        if url_s is None:
            raise SystemExit(f"the console did not print its URL within {TIMEOUT:.0f} s")
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=TIMEOUT) as answer:
            answer.read()
            status = answer.status
        page_s = time.monotonic() - started
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
    return {"url_line_s": url_s, "first_page_s": page_s, "http_status": status, "exit_status": proc.returncode}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--problem", default="insertion")
    p.add_argument("--starts", type=int, default=3)
    p.add_argument("--out", default=str(HERE / "console.json"))
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as empty:
        cold = one_start(args.problem, empty)
    one_start(args.problem)  # fills the user's disk cache of compiled steps, if it was empty
    starts = [one_start(args.problem) for _ in range(args.starts)]
    result = {"command": command_line(), "problem": args.problem, "nproc": os.cpu_count(), "cold": cold,
              "starts": starts,
              "max_url_line_s": max(s["url_line_s"] for s in starts),
              "max_first_page_s": max(s["first_page_s"] for s in starts)}
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
