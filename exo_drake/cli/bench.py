"""`exo-drake bench`: controller tick timings, closed-loop real-time factor
and peak memory, in one run; prints a table, writes bench.json.

Ticks are timed on :func:`exo_drake.runs.bench.walking_stream`, one periodic
discrete update of the controller Diagram each, the garbage collector
frozen: ``wecc_tick_us`` (the fused WECC tick), ``rebuilt_qp_tick_us`` (the
QP rebuilt as a ``MathematicalProgram`` every tick), ``simplified_tick_us``
(the fused simplified tick), and the multi-system WECC Diagram. Method and
numbers: docs/performance.md.
"""

from __future__ import annotations

import argparse
import json

from exo_drake.runs.bench import run_bench
from exo_drake.config.params import load_params


CLOSED_LOOP_GOAL = 0.6   # closed loop / bare plant real-time factor


def _row(name: str, t: dict) -> str:
    return (f"  {name:<34s} {t['median']:9.1f} {t['p99']:9.1f} "
            f"{t['max']:9.1f}")


def format_table(result: dict, details: dict) -> str:
    lines = [f"machine: {result['machine']}",
             f"stream: {details['stream']['ticks']} ticks, gait states "
             f"{details['stream']['gait_states']}, QP paths "
             f"{details['stream']['qp_paths']}, torque limit active "
             f"{100 * details['stream']['torque_limit_active']:.0f}% / "
             f"velocity bound active "
             f"{100 * details['stream']['velocity_bound_active']:.0f}% "
             "of ticks",
             "",
             f"  {'controller tick [µs]':<34s} {'median':>9s} {'p99':>9s} "
             f"{'max':>9s}",
             _row("WECC (fused, fast path)", result["wecc_tick_us"]),
             _row("WECC, QP rebuilt every tick", result["rebuilt_qp_tick_us"]),
             _row("WECC multi-system Diagram", details["wecc_diagram_tick_us"]),
             _row("simplified (Appendix A), fused",
                  result["simplified_tick_us"]),
             f"  speed-up vs rebuilt QP (medians): "
             f"{result['speedup_vs_rebuilt']:.1f}x",
             "",
             f"  real-time factor ({details['sim_duration']:g} s simulated, "
             f"{details['time_step'] * 1e3:g} ms plant step):",
             f"    bare plant (no Python system)    "
             f"{result['realtime_factor']['bare_plant']:7.2f}x",
             f"    WECC transparency closed loop    "
             f"{result['realtime_factor']['wecc']:7.2f}x   "
             f"{result['wecc_vs_bare_plant']:.2f} of the bare plant's "
             f"(goal >= {CLOSED_LOOP_GOAL:g})",
             f"    no controller (WECC observing)   "
             f"{result['realtime_factor']['none']:7.2f}x",
             "    WECC / bare plant per round: "
             + ", ".join(f"{x:.2f}" for x in details["round_ratios"])
             + " (the median round shown)",
             f"  peak RSS of a {details['rss_duration']:g} s trial incl. its "
             f"log: {result['peak_rss_mb']:.0f} MB"]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    quick = bool(args.quick)
    ticks = args.ticks or (400 if quick else 6000)
    sim = args.sim_duration or (0.5 if quick else 10.0)
    rss = args.rss_duration or (1.0 if quick else 65.0)
    rounds = (1 if quick else 3) if args.rounds is None else args.rounds
    if rounds < 1:
        raise SystemExit(f"exo-drake bench: error: --rounds: must be >= 1, "
                         f"got {rounds}")
    params = load_params(args.params)
    result, details = run_bench(params, ticks=ticks, sim_duration=sim,
                                rss_duration=rss, rounds=rounds,
                                log=lambda m: print(m, flush=True))
    print()
    print(format_table(result, details))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bench.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {path}")
    return 0
