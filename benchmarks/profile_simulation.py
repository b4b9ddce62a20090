"""Where the closed-loop simulation's time goes: a cProfile of the default
scenario, grouped by where the time is spent, per 3 ms control tick.

    python benchmarks/profile_simulation.py [--duration 10]
        [--controller wecc|simplified|none] [--controller-form fused|diagram]
        [--scenario FILE] [--set key=value ...]

Groups (exclusive time of each function, summed):

* ``Drake C++`` -- the time inside ``Simulator.AdvanceTo`` that is not in a
  Python callback: the MultibodyPlant step (SAP, contact, bushings), the
  C++ systems, event dispatch and the C++ <-> Python transitions;
* ``station Python`` per file of ``exo_drake/station/`` (sensors, drive,
  ground truth, person reference);
* ``controller Python`` (``exo_drake/control``, dynamics, the compiled
  kernels' Python entry points);
* ``numpy / other Python`` (what those callbacks call).

Before the profile, two unprofiled runs give the reference: the scenario's
closed loop and the bare plant (``exo_drake.station.bare_plant``: the same
MultibodyPlant and person reference, no Python system), in µs per tick;
their difference is what the station's and the controller's systems, the
loggers and the event dispatch cost.

cProfile's overhead inflates the Python groups (each call costs ~1 µs more);
use ``exo-drake bench`` for real-time factors and this for shares.
"""

import argparse
import cProfile
import pstats
import sys
import time
from collections import defaultdict

from pydrake.systems.analysis import Simulator

from exo_drake.runs.bench import bare_plant_realtime_factor
from exo_drake.runs.simulation import build_simulation, run_simulation
from exo_drake.config.scenario import load_scenario


def _group(filename: str, func: str) -> str:
    f = filename.replace("\\", "/")
    if "exo_drake/station/" in f:
        return "station Python: " + f.rsplit("/", 1)[-1]
    if any(k in f for k in ("exo_drake/control/", "exo_drake/dynamics",
                            "exo_drake/dynamics/jit.py")):
        return "controller Python"
    if "exo_drake/" in f:
        return "exo_drake other (logging, run loop)"
    if "AdvanceTo" in func:
        return "Drake C++ (plant step, C++ systems, dispatch)"
    return "numpy / other Python"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--controller", choices=("wecc", "simplified", "none"),
                    default="wecc")
    ap.add_argument("--controller-form", choices=("fused", "diagram"),
                    help="the fused tick (default) or the multi-system Diagram")
    ap.add_argument("--scenario", default=None,
                    help="scenario YAML (default: models/scenarios/default.yaml)")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--top", type=int, default=15,
                    help="list the N functions of most exclusive time, with "
                         "their calls per tick (0: none)")
    args = ap.parse_args(argv)
    form = ([f"controller.form={args.controller_form}"]
            if args.controller_form else [])
    s = load_scenario(args.scenario, [f"duration={args.duration}",
                             f"controller={args.controller}", *form,
                             *args.overrides])
    # Unprofiled run first: the real-time factor without cProfile's cost.
    plain = run_simulation(s)
    bare_rtf = bare_plant_realtime_factor(s)
    # Profiled: only the simulation loop (the build, numba loading and the
    # first events are outside it).
    sim = build_simulation(s)
    simulator = Simulator(sim.diagram)
    root = simulator.get_mutable_context()
    sim.station.set_initial_state(root, 0.0)
    simulator.Initialize()
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    simulator.AdvanceTo(s.duration)
    prof.disable()
    wall = time.perf_counter() - t0
    st = pstats.Stats(prof)
    groups = defaultdict(float)
    for (filename, _line, func), (_cc, _nc, tottime, _ct, _callers) in \
            st.stats.items():
        groups[_group(filename, func)] += tottime
    ticks = s.duration / 0.003
    print(f"{args.controller}, {s.duration:g} s at time_step "
          f"{s.time_step * 1e3:g} ms: real-time factor "
          f"{plain.realtime_factor:.2f}x unprofiled "
          f"({plain.wall_time / ticks * 1e6:.0f} us per 3 ms tick, build "
          f"included); profiled loop {wall / ticks * 1e6:.0f} us per tick")
    loop_us = 0.003 / plain.realtime_factor * 1e6
    bare_us = 0.003 / bare_rtf * 1e6
    print(f"unprofiled, us per 3 ms tick: closed loop {loop_us:.0f} "
          f"(RTF {plain.realtime_factor:.2f}x), bare plant {bare_us:.0f} "
          f"(RTF {bare_rtf:.2f}x): ratio {plain.realtime_factor / bare_rtf:.2f}; "
          f"{loop_us - bare_us:.0f} us per tick beyond the plant")
    total = sum(groups.values())
    print(f"{'where':52s} {'us/tick':>8s} {'share':>6s}")
    for name, sec in sorted(groups.items(), key=lambda kv: -kv[1]):
        print(f"{name:52s} {sec / ticks * 1e6:8.0f} {sec / total:6.1%}")
    if args.top:
        rows = sorted(((tt, nc, f, ln, fn) for (f, ln, fn), (_cc, nc, tt, _ct,
                                                             _cl)
                       in st.stats.items()), reverse=True)[:args.top]
        print(f"\n{'function (file:line)':60s} {'calls/tick':>10s} "
              f"{'us/tick':>8s}")
        for tt, nc, f, ln, fn in rows:
            where = f"{fn} ({f.rsplit('/', 1)[-1]}:{ln})"
            print(f"{where[:60]:60s} {nc / ticks:10.2f} "
                  f"{tt / ticks * 1e6:8.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
