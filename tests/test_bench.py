"""`exo-drake bench --quick`: runs end to end and writes bench.json with the
schema of issue 7 (a smoke test: tiny tick counts, no timing asserts)."""

import argparse
import json
import subprocess
import sys

from exo_drake.runs.bench import median_round
from exo_drake.cli import bench
import pytest

pytestmark = pytest.mark.slow  # closed-loop simulations: -m 'not slow' skips

TICK_KEYS = ("wecc_tick_us", "simplified_tick_us", "rebuilt_qp_tick_us")


def test_bench_quick_writes_the_schema(tmp_path, capsys):
    args = argparse.Namespace(out=tmp_path, ticks=40, sim_duration=0.1,
                              rss_duration=0.2, quick=True, params=None,
                              rounds=2)
    assert bench.run(args) == 0
    data = json.loads((tmp_path / "bench.json").read_text())
    assert set(data) == {*TICK_KEYS, "speedup_vs_rebuilt", "realtime_factor",
                         "wecc_vs_bare_plant", "peak_rss_mb", "machine",
                         "worker_start_s", "protocol_projected_min",
                         "paper_protocol_projected_min",
                         "peak_rss_mb_by_kernels", "aot_build_s"}
    # --quick: the start with the kernel cache only (the cold one compiles
    # every kernel, about a minute; the ahead-of-time module takes two)
    assert data["worker_start_s"]["cold"] is None
    assert data["worker_start_s"]["aot"] is None
    assert data["aot_build_s"] is None
    assert data["peak_rss_mb_by_kernels"]["aot"] is None
    assert data["peak_rss_mb"] == data["peak_rss_mb_by_kernels"]["jit"]
    assert data["worker_start_s"]["warm"] > 0
    assert data["protocol_projected_min"] > 0
    # the paper's protocol alone: the same measurements, fewer trials
    assert 0 < data["paper_protocol_projected_min"] \
        < data["protocol_projected_min"]
    for key in TICK_KEYS:
        t = data[key]
        assert set(t) == {"median", "p99", "max"}
        assert 0 < t["median"] <= t["p99"] <= t["max"]
    assert data["speedup_vs_rebuilt"] == (
        data["rebuilt_qp_tick_us"]["median"] / data["wecc_tick_us"]["median"])
    assert set(data["realtime_factor"]) == {"bare_plant", "wecc", "none"}
    assert all(v > 0 for v in data["realtime_factor"].values())
    assert data["wecc_vs_bare_plant"] == (data["realtime_factor"]["wecc"]
                                          / data["realtime_factor"]["bare_plant"])
    assert data["peak_rss_mb"] > 50  # pydrake alone is larger than that
    assert "cores" in data["machine"] and "drake" in data["machine"]
    table = capsys.readouterr().out
    assert "WECC (fused, fast path)" in table and "real-time factor" in table
    # Two interleaved rounds; the reported factors are those of the round
    # with the lower-middle ratio, which the table lists per round.
    line = next(x for x in table.splitlines() if "per round" in x)
    ratios = [float(x) for x in line.split(":")[1].split("(")[0].split(",")]
    assert len(ratios) == 2
    assert round(data["wecc_vs_bare_plant"], 2) == min(ratios)
    assert "bare plant (no Python system)" in table
    # 63 walking trials (the paper's 5 conditions and the closed-chain WECC
    # in both experiments: 7 conditions x 3 subjects x 3) and 8 chirps, each
    # condition measured once
    assert "63 trials of 65 s, 8 chirps" in table
    assert ("the paper's protocol alone (--conditions no-drive,simplified,"
            "wecc)") in table
    assert "45 trials of 65 s, 8 chirps" in table
    for cond in ("transparency/no-drive", "transparency/simplified",
                 "transparency/wecc", "transparency/wecc-closed-chain",
                 "haptic/simplified", "haptic/wecc",
                 "haptic/wecc-closed-chain"):
        assert cond in table
    assert "0 functions compiled" in table      # the suite's cache is warm


def test_median_round_is_the_middle_ratio():
    runs = [{"wecc": w, "bare_plant": 1.0} for w in (0.7, 0.5, 0.6)]
    assert median_round(runs) == 2            # 0.6 of 0.5, 0.6, 0.7
    assert median_round(runs[:2]) == 1        # even count: the lower one
    assert median_round(runs[:1]) == 0


def test_bench_rejects_zero_rounds(tmp_path):
    args = argparse.Namespace(out=tmp_path, ticks=40, sim_duration=0.1,
                              rss_duration=0.2, quick=True, params=None,
                              rounds=0)
    with pytest.raises(SystemExit, match="--rounds: must be >= 1, got 0"):
        bench.run(args)


def test_a_trials_peak_memory_is_its_own_not_its_parents():
    # The bench starts the 65 s trial from its own large process. With 1.5 GB
    # resident here, a child reading getrusage's ru_maxrss reports >= 1.5 GB
    # (Linux keeps the replaced image's peak across exec); peak_rss_mb()
    # reads the child's own high-water mark: the interpreter with
    # exo_drake.runs.probes imported, measured ~300 MB, far below 1 GB.
    held = bytearray(1536 * 1024 * 1024)
    held[::4096] = b"\x01" * len(held[::4096])    # touch every page
    code = ("import resource, json\n"
            "from exo_drake.runs.probes import peak_rss_mb\n"
            "print(json.dumps([peak_rss_mb(), resource.getrusage("
            "resource.RUSAGE_SELF).ru_maxrss / 1024]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True,
                         text=True, check=True).stdout
    own, rusage = json.loads(out.strip().splitlines()[-1])
    del held
    assert 50 < own < 1024, (own, rusage)   # rusage: >= 1536 on Linux
