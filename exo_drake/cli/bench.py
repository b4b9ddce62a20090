"""`exo-drake bench`: controller tick timings, closed-loop real-time factor
and peak memory, in one run; prints a table, writes bench.json.

Ticks are timed on :func:`exo_drake.runs.bench.walking_stream`, one periodic
discrete update of the controller Diagram each, the garbage collector
frozen: ``wecc_tick_us`` (the fused WECC tick), ``rebuilt_qp_tick_us`` (the
QP rebuilt as a ``MathematicalProgram`` every tick), ``simplified_tick_us``
(the fused simplified tick), and the multi-system WECC Diagram. Beside them:
``worker_start_s`` (a new process importing the package and building the
protocol's closed loops, with numba's kernel cache and, not with
``--quick``, with an empty one and with the kernels compiled ahead of
time), ``peak_rss_mb`` (a 65 s trial's; not with ``--quick``, with the
ahead-of-time kernels, built first unless they exist: ``aot_build_s``,
and ``peak_rss_mb_by_kernels``), ``protocol_projected_min`` (``exo-drake experiment
all`` projected from one ``--sim-duration`` trial of each condition and one
chirp, :mod:`exo_drake.experiments.protocol.projection`) and
``paper_protocol_projected_min`` (the paper's protocol alone, its five
conditions: ``--conditions no-drive,simplified,wecc``). Method and numbers:
docs/performance.md.
"""

from __future__ import annotations

import argparse
import json

from exo_drake.config.params import load_params
from exo_drake.experiments.protocol.projection import project_protocol
from exo_drake.runs.bench import run_bench


# Issue 27's goals for the WECC closed loop: its real-time factor over the
# bare plant's, and its own.
CLOSED_LOOP_GOAL = 0.8
CLOSED_LOOP_RT_GOAL = 6.0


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
             f"(goals >= {CLOSED_LOOP_GOAL:g} of it, >= "
             f"{CLOSED_LOOP_RT_GOAL:g}x)",
             f"    no controller (WECC observing)   "
             f"{result['realtime_factor']['none']:7.2f}x",
             "    WECC / bare plant per round: "
             + ", ".join(f"{x:.2f}" for x in details["round_ratios"])
             + " (the median round shown)",
             f"  peak RSS of a {details['rss_duration']:g} s trial incl. its "
             f"log: {result['peak_rss_mb']:.0f} MB"]
    peaks = result["peak_rss_mb_by_kernels"]
    lines.append("    by kernels: " + ", ".join(
        f"{label} " + ("skipped (--quick)" if peaks[kind] is None
                       else f"{peaks[kind]:.0f} MB")
        for kind, label in (("aot", "ahead of time (no numba)"),
                            ("jit", "numba"))))
    build = details["aot_build"]
    lines.append("  the kernels compiled ahead of time: " + (
        "skipped (--quick)" if build is None else
        f"built in {build['seconds']:.0f} s ({build['kernels']} kernels)"
        if build["built"] else "already built for these sources"))
    start = details["worker_start"]
    for kind, label in (("warm", "numba, kernels in the cache"),
                        ("cold", "numba, empty cache, every kernel compiled"),
                        ("aot", "ahead-of-time kernels")):
        s = start[kind]
        lines.append(f"  a new worker's start, {label}: " + (
            "skipped (--quick)" if s is None else
            f"{s['process_s']:.1f} s (builds {s['build_s']:.1f} s, "
            f"{s['compiled']} functions compiled)"))
    if start["cold"] is not None:
        lines.append("    compile time per worker (cold - warm builds): "
                     f"{start['cold']['build_s'] - start['warm']['build_s']:.1f}"
                     " s")
    pr = details["protocol"]
    lines.append(f"  the protocol's projected wall time: "
                 f"{result['protocol_projected_min']:.1f} min ({pr['trials']} "
                 f"trials of 65 s, {pr['chirps']} chirps, {pr['workers']} "
                 f"workers; kernels cached):")
    for key, c in pr["conditions"].items():
        lines.append(f"    {key:<26s} {c['realtime_factor']:5.2f}x real time, "
                     f"{c['trial_s']:5.1f} s per trial")
    lines.append(f"    {'friction chirp':<26s} {pr['chirp_s']:5.1f} s per chirp")
    pp = pr["paper"]
    lines.append(f"  the paper's protocol alone (--conditions "
                 f"{','.join(pp['conditions'])}): "
                 f"{result['paper_protocol_projected_min']:.1f} min "
                 f"({pp['trials']} trials of 65 s, {pp['chirps']} chirps, "
                 f"{pr['workers']} workers; the same measurements)")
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
    def log(message: str) -> None:
        print(message, flush=True)

    result, details = run_bench(params, ticks=ticks, sim_duration=sim,
                                rss_duration=rss, rounds=rounds,
                                cold_start=not quick, aot_kernels=not quick,
                                log=log)
    details["protocol"] = project_protocol(
        trial_duration=sim, chirp_period=min(max(sim, 1.0), 60.0), log=log)
    result["protocol_projected_min"] = details["protocol"]["projected_s"] / 60
    result["paper_protocol_projected_min"] = (
        details["protocol"]["paper"]["projected_s"] / 60)
    print()
    print(format_table(result, details))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bench.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {path}")
    return 0
