"""What the tests of the DDS node share: a domain per test worker, a node in a subprocess, a
robot played by the test, a short problem.

Every test uses flexopt's loopback configuration (CYCLONEDDS_URI unset here) and a DDS domain of
its own: pytest-xdist's worker number picks a block of 10 domains (workers run files in
parallel), a test file an offset within it."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def domain(offset: int) -> int:
    """A DDS domain for this test worker (0-9 within its block)."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    return 100 + 10 * (int(worker[2:]) % 12) + offset


def env() -> dict[str, str]:
    """The environment of a child: the loopback configuration (no CYCLONEDDS_URI of the user's)."""
    out = dict(os.environ)
    out.pop("CYCLONEDDS_URI", None)
    return out


def start(*args: str, log: Path) -> subprocess.Popen:
    """``flexopt ARGS`` in a subprocess, its stdout and stderr to ``log``."""
    return subprocess.Popen([sys.executable, "-m", "flexopt", *args], stdout=open(log, "w"),
                            stderr=subprocess.STDOUT, cwd=ROOT, env=env())


def wait_for(text: str, log: Path, timeout: float = 600.0) -> None:
    """Until ``text`` shows in ``log`` (AssertionError with the log after ``timeout`` s)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if text in log.read_text():
            return
        time.sleep(0.1)
    raise AssertionError(f"{text!r} not in {log} within {timeout} s:\n{log.read_text()}")


def stop(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 30.0) -> int:
    """Send ``sig`` and wait for the exit status (killed after ``timeout`` s)."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def short_insertion(path: Path, scale: float = 0.1) -> Path:
    """problems/insertion.yaml with its segments ``scale`` times as long, written to ``path``."""
    data = yaml.safe_load((ROOT / "problems" / "insertion.yaml").read_text())
    for segment in data["tip_path"]:
        segment["duration"] = round(segment["duration"] * scale, 6)
    path.write_text(yaml.safe_dump(data))
    return path
