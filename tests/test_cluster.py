"""Monte Carlo on a Dask cluster: a real scheduler and two workers, each its own process
on 127.0.0.1, give the same per-trial numbers as the joblib run on this machine."""
from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from flexopt.cli import main
from flexopt.sim import montecarlo as mc

distributed = pytest.importorskip("distributed")

ROBOTS, CONTROLLERS, TRIALS = ["surgical-4"], ["ik", "pinv"], 2
DASK = [sys.executable, "-m", "dask"]


def _stop(procs: list[subprocess.Popen]) -> None:
    """Terminate the processes this test started (workers first), waiting a bounded time."""
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
    for p in reversed(procs):
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5)


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory) -> str:
    """The address of a scheduler with two one-thread workers, all bound to 127.0.0.1."""
    tmp = tmp_path_factory.mktemp("dask")
    file = tmp / "scheduler.json"
    logs = [open(tmp / f"{name}.log", "w") for name in ("scheduler", "worker-0", "worker-1")]
    procs = [subprocess.Popen(DASK + ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                      "--scheduler-file", str(file)], stdout=logs[0], stderr=subprocess.STDOUT)]
    try:
        deadline = time.monotonic() + 120  # generous: a loaded machine starts Python slowly
        while not file.is_file() or not file.read_text().strip():
            assert procs[0].poll() is None, (tmp / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "the scheduler wrote no scheduler file in 120 s"
            time.sleep(0.2)
        for i in (1, 2):
            procs.append(subprocess.Popen(
                DASK + ["worker", "--scheduler-file", str(file), "--nworkers", "1", "--nthreads", "1",
                        "--host", "127.0.0.1", "--no-dashboard", "--local-directory", str(tmp / f"w{i}")],
                stdout=logs[i], stderr=subprocess.STDOUT))
        address = json.loads(file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=180)
            assert len(client.scheduler_info()["workers"]) == 2
        yield address
    finally:
        _stop(procs)
        for log in logs:
            log.close()


@pytest.fixture(scope="module")
def local_result() -> dict:
    return mc.montecarlo(ROBOTS, CONTROLLERS, TRIALS, jobs=1, progress=False)


@pytest.mark.slow
def test_cluster_run_equals_the_joblib_run(scheduler, local_result):
    remote = mc.montecarlo(ROBOTS, CONTROLLERS, TRIALS, progress=False, scheduler=scheduler)
    assert len(remote["runs"]) == len(ROBOTS) * TRIALS * len(CONTROLLERS)
    # the same tasks in the same order, every per-trial number identical (no tolerance)
    assert remote["runs"] == local_result["runs"]
    assert remote["summary"] == local_result["summary"]
    assert remote["scheduler"] == scheduler and local_result["scheduler"] is None
    assert {(r["seed"], r["controller"]) for r in remote["runs"]} == {
        (s, c) for s in range(TRIALS) for c in CONTROLLERS}


@pytest.mark.slow
def test_cli_scheduler_option_writes_the_same_runs(scheduler, local_result, tmp_path):
    out = tmp_path / "mc"
    assert main(["montecarlo", "--trials", str(TRIALS), "--robots", ",".join(ROBOTS), "--controllers",
                 ",".join(CONTROLLERS), "--scheduler", scheduler, "--out", str(out)]) == 0
    written = json.loads((out / "montecarlo.json").read_text())
    assert written["runs"] == json.loads(json.dumps(local_result["runs"]))


@pytest.mark.slow
def test_local_cluster(local_result):
    result = mc.montecarlo(ROBOTS, CONTROLLERS[:1], 1, jobs=2, progress=False, scheduler="local")
    assert result["runs"] == [r for r in local_result["runs"] if r["seed"] == 0 and r["controller"] == "ik"]


def test_unreachable_scheduler_is_one_line(monkeypatch, capsys):
    monkeypatch.setattr(mc, "CONNECT_TIMEOUT", 2)
    assert main(["montecarlo", "--trials", "1", "--robots", "surgical-4", "--controllers", "ik",
                 "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach a Dask scheduler" in err[0]
