"""`exo-drake bench --quick`: runs end to end and writes bench.json with the
schema of issue 7 (a smoke test: tiny tick counts, no timing asserts)."""

import argparse
import json

from exo_drake.benchmarking import median_round
from exo_drake.commands import bench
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
                         "wecc_vs_bare_plant", "peak_rss_mb", "machine"}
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
