"""Soak test (not in CI): a long default WECC walk must not degrade.

    python benchmarks/soak.py [--duration 600] [--window 60] [--out DIR]
        [--set key=value ...] [--log runs/.../log.npz]

Simulates the default scenario (WECC, transparency) for ``--duration``
seconds (10 minutes by default; about 20-25 min of wall time on 2 cores)
into a run folder, or re-analyses an existing ``log.npz`` with ``--log``,
and checks, window by window of ``--window`` seconds:

* no ``QP_FAILED`` tick anywhere (Fault bit 4: the virtual-mass QP of eq.
  21-27 infeasible or failed, the safe command used instead; ticks at which
  a joint beyond q̇_max brakes at its torque limit, ``SPEED_LIMITED``, are
  counted per window but are not failures);
* the interaction metrics of ``metrics.json`` (mean |tau_int| of the
  ground truth and of the estimate per joint and phase, Nm/kg) of the last
  window within 5 % of the first (which starts after the usual 5 s
  discard).

Also prints, per window, the ticks at the 80 Nm limit, the peak joint
speed and the fault ticks. Exit code 0 if both checks pass, 1 if not.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from exo_drake.logs.log_schema import load_log
from exo_drake.logs.metrics import summarize
from exo_drake.ports import Fault
from exo_drake.config.scenario import load_scenario
from exo_drake.runs.simulation import run_simulation

TOLERANCE = 0.05
DISCARD_S = 5.0


def window(log: dict, t0: float, t1: float) -> dict:
    t = log["t"]
    sel = (t >= t0) & (t < t1)
    return {k: (v[sel] if getattr(v, "shape", ())[:1] == t.shape else v)
            for k, v in log.items()}


def metrics_of(log: dict, body_mass: float) -> dict[str, float]:
    m = summarize(log, body_mass, discard_s=0.0)
    out = {}
    for kind, block in (("true", m["interaction_torque_nm_per_kg"]),
                        ("estimated", m["interaction_torque_nm_per_kg"])):
        for j, phases in block.items():
            for ph, v in phases.items():
                out[f"{j}/{ph}/{kind}"] = v[kind]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--window", type=float, default=60.0)
    ap.add_argument("--out", default=None, help="run folder (default "
                    "runs/<date>-soak)")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--log", default=None,
                    help="analyse this log.npz instead of simulating")
    args = ap.parse_args(argv)
    sc = load_scenario(None, [*args.overrides,
                                      f"duration={args.duration!r}"])
    if args.log:
        log = load_log(args.log)
        wall = None
    else:
        out = Path(args.out or f"runs/{time.strftime('%Y%m%d-%H%M%S')}-soak")
        t0 = time.perf_counter()
        r = run_simulation(sc, out_dir=out, progress=True)
        wall = time.perf_counter() - t0
        log = r.log
        print(f"run folder: {out}")
    t = log["t"]
    end = float(t[-1])
    mass = sc.subject.body_mass
    fault = log["fault"].astype(int)
    print(f"{sc.controller_name} / {sc.controller.mode}, {end:.0f} s simulated"
          + (f" in {wall / 60:.1f} min" if wall else ""))
    print(f"{'window [s]':>14} {'QP_FAILED':>9} {'SPEED_LIMITED':>13} "
          f"{'faults':>6} {'at 80 Nm':>8} "
          f"{'max|v|':>6} {'hip/st true':>11} {'knee/st true':>12} "
          f"{'hip/sw true':>11} {'knee/sw true':>12}")
    starts = np.arange(DISCARD_S, end - args.window + 1e-9, args.window)
    rows = {}
    for a in starts:
        w = window(log, a, a + args.window)
        f = w["fault"].astype(int)
        m = metrics_of(w, mass)
        rows[a] = m
        print(f"{a:6.0f}-{a + args.window:<7.0f} "
              f"{np.count_nonzero(f & Fault.QP_FAILED):9d} "
              f"{np.count_nonzero(f & Fault.SPEED_LIMITED):13d} "
              f"{np.count_nonzero(f):6d} "
              f"{int(np.sum(np.abs(w['motor_torque']) >= 79.99)):8d} "
              f"{np.max(np.abs(w['v'][:, 1:])):6.2f} "
              f"{m['hip/stance/true']:11.3f} {m['knee/stance/true']:12.3f} "
              f"{m['hip/swing/true']:11.3f} {m['knee/swing/true']:12.3f}")
    # the first window and the last full one ending at the end of the run
    first = rows[starts[0]]
    last = metrics_of(window(log, end - args.window, end + 1e-9), mass)
    worst_key, worst = max(((k, abs(last[k] / first[k] - 1.0))
                            for k in first if first[k]),
                           key=lambda kv: kv[1])
    true_key, true_worst = max(((k, abs(last[k] / first[k] - 1.0))
                                for k in first if first[k]
                                and k.endswith("/true")), key=lambda kv: kv[1])
    qp = int(np.count_nonzero(fault & Fault.QP_FAILED))
    ok = qp == 0 and worst <= TOLERANCE
    if qp:
        at = ", ".join(f"{x:.3f}" for x in t[(fault & Fault.QP_FAILED) != 0][:10])
        print(f"QP_FAILED at t = {at} s")
    print(f"QP_FAILED ticks: {qp}; largest change of an interaction metric "
          f"from the first to the last {args.window:g} s: {worst * 100:.1f} % "
          f"({worst_key}; of the ground truth: {true_worst * 100:.1f} %, "
          f"{true_key}); limit {TOLERANCE * 100:.0f} %: "
          + ("PASS" if ok else "FAIL"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
