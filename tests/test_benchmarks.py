"""Smoke test of the benchmark command: it runs and writes the JSON it promises (no timing checks)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_benchmark_runs_and_writes_json(tmp_path):
    out, md = tmp_path / "bench.json", tmp_path / "RESULTS.md"
    subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick", "--steps", "3",
                    "--warmup", "2", "--memory-steps", "40", "--sizes", "3x32,2x8", "--out", str(out),
                    "--markdown", str(md)],
                   check=True, capture_output=True, text=True, timeout=600)
    data = json.loads(out.read_text())
    assert {"command", "machine", "settings", "sizes", "memory", "targets"} <= data.keys()
    assert data["command"].startswith("python benchmarks/run.py --quick --steps 3 ")  # how to make it again
    assert {"nproc", "cpu", "python"} <= data["machine"].keys()
    sizes = {(r["modules"], r["components"]) for r in data["sizes"]}
    assert {(3, 32), (2, 8)} == sizes
    for r in data["sizes"]:
        assert r["ratio_qp_pinv_median"] > 0
        assert r["compilations_while_timing"] == 0  # Loop prepares every size it can need
        for name in ("qp", "pinv"):
            assert {"median_us", "p99_us"} <= r[name]["total"].keys()
            assert {"model", "tasks", "model_update"} <= r[name]["parts"].keys()
        assert "qp_solve" in r["qp"]["parts"] and "pinv" in r["pinv"]["parts"]
    ref = next(r for r in data["sizes"] if (r["modules"], r["components"]) == (3, 32))
    assert {"model", "tasks", "qp_build", "qp_solve"} <= ref["qp_vm"]["parts"].keys()  # the VM, same run
    assert ref["speedup_compiled_median"] > 0
    assert ref["qp_arm"]["joints"] == 7 and ref["ratio_arm_ideal_median"] > 0  # qp on the Panda, same run
    assert data["arm"]["median_us"] == ref["qp_arm"]["total"]["median_us"]
    assert {"peak_rss_mb", "rss_growth_mb_per_10k_steps"} <= data["memory"].keys()
    assert "| M | K |" in md.read_text()


def test_default_sizes_are_both_sweeps():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import run
    assert set(run.sizes()) == {(m, 32) for m in (2, 3, 4, 6, 8)} | {(3, k) for k in (8, 32, 128, 256)}


@pytest.mark.slow
def test_a_retraction_run_is_replayed_phase_by_phase():
    """benchmarks/retraction_seed.py: the way-in and way-out clearances of one retraction run."""
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "retraction_seed.py"), "chain-2", "0"],
                          check=True, capture_output=True, text=True, timeout=600)
    line = done.stdout.strip()
    assert line.startswith("chain-2 seed 0: min clearance [mm] 0-to ") and "4-retract " in line
    assert "retraction done True" in line
    bad = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "retraction_seed.py"), "chain-9", "0"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "chain-9" in bad.stderr.strip().splitlines()[-1]


@pytest.mark.slow
def test_the_step_benchmark_writes_its_figures_and_goals(tmp_path):
    out = tmp_path / "step.json"
    subprocess.run([sys.executable, str(ROOT / "benchmarks" / "step.py"), "--steps", "5", "--sweep-steps", "2",
                    "--warmup", "2", "--memory-steps", "1100", "--imports", "1", "--no-compile", "--out", str(out)],
                   check=True, capture_output=True, text=True, timeout=900)
    data = json.loads(out.read_text())
    assert data["command"].startswith("python benchmarks/step.py --steps 5 ")
    ref = data["reference"]
    assert ref["compilations_while_timing"] == 0 and ref["qp_sizes"][0]["variables"] >= 12
    assert ref["daqp"]["median_us"] > 0 and ref["ratio_qp_daqp_median"] == ref["qp"]["median_us"] / ref["daqp"]["median_us"]
    assert {(r["modules"], r["components"]) for r in data["sweep"]} == (
        {(m, 32) for m in (2, 3, 4, 6, 8)} | {(3, k) for k in (8, 128, 256)})
    assert data["memory"]["steps"] == 1100 and "growth_after_1000_mb" in data["memory"]
    assert data["imports"]["flexopt_beyond_core_s"] > 0
    assert set(data["goals"]) >= {"qp_median_over_daqp", "qp_p99_over_daqp_median", "qp_over_pinv", "import_s",
                                  "peak_rss_mb", "growth_M", "growth_K"}
