"""Closed loops side by side in one process: each controller's closed loop and
the bare plant built once, then interleaved ``AdvanceTo`` rounds, so that the
machine's drifting speed hits every configuration alike.

    python benchmarks/compare_closed_loops.py [--duration 3] [--rounds 5]
        [--loops simplified simplified-diagram wecc wecc-diagram none]

Prints, per configuration, the median wall time per 3 ms control tick over the
rounds, each round's time, and the median over rounds of bare plant / this
(the ratio `exo-drake bench` reports for WECC). Loop names: ``KIND`` or
``KIND-diagram`` (``controller=KIND``, the multi-system form), ``none`` (WECC
observing, zero command).
"""

import argparse
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from exo_drake.config.params import load_params
from exo_drake.runs.simulation import build_simulation
from exo_drake.config.scenario import load_scenario
from exo_drake.station.bare_plant import make_bare_plant

LOOPS = ("simplified", "simplified-diagram", "wecc", "wecc-diagram", "none")


def _closed_loop(name: str, duration: float):
    kind, _, form = name.partition("-")
    sim = build_simulation(load_scenario(None, [
        f"duration={duration}", f"controller={kind}",
        *([f"controller.form={form}"] if form else [])]))
    return sim.diagram, (lambda c: sim.station.set_initial_state(c, 0.0))


def _round(diagram, init, duration: float) -> float:
    """Wall time of one ``AdvanceTo(duration)`` from the initial state [s]."""
    sim = Simulator(diagram)
    init(sim.get_mutable_context())
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(duration)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=3.0,
                    help="simulated seconds per round (default 3)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--loops", nargs="+", choices=LOOPS,
                    default=["simplified", "simplified-diagram", "wecc"])
    args = ap.parse_args(argv)
    if args.rounds < 1 or not args.duration > 0:
        ap.error("--rounds must be >= 1 and --duration > 0")
    base = load_scenario(None, [f"duration={args.duration}"])
    bare = make_bare_plant(base)
    built = {name: _closed_loop(name, args.duration) for name in args.loops}
    built["bare plant"] = (bare.diagram, bare.set_initial_state)
    ticks = args.duration / load_params().control_period
    us = {name: [] for name in built}
    for _ in range(args.rounds):
        for name, (diagram, init) in built.items():
            us[name].append(_round(diagram, init, args.duration) / ticks * 1e6)
    bp = np.array(us["bare plant"])
    print(f"{'loop':<20s} {'us/tick':>8s}  {'bare/this':>9s}  rounds [us/tick]")
    for name, v in us.items():
        v = np.array(v)
        print(f"{name:<20s} {np.median(v):8.0f}  {np.median(bp / v):9.3f}  "
              + " ".join(f"{x:.0f}" for x in v))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
