"""The closed loop's log from the fused controller's held feedthrough
against the log evaluating its live feedthrough ports at every tick
(issue 27): both simulations built once in one process, then interleaved
rounds of ``AdvanceTo`` timed with the thread's CPU time.

    python benchmarks/held_feedthrough.py [--rounds 12] [--chunk 1.5]
        [--set key=value ...]

Prints each form's median µs per 3 ms tick, its rounds, and the median of
the per-round differences (held − live).
"""

import argparse
import statistics
import time

from pydrake.systems.analysis import Simulator

from exo_drake.config.scenario import load_scenario
from exo_drake.runs import simulation

WARM_UP = 0.5   # s simulated before the first round


def _built(scenario, duration):
    sim = simulation.build_simulation(scenario)
    simulator = Simulator(sim.diagram)
    root = simulator.get_mutable_context()
    sim.station.set_initial_state(root, 0.0)
    simulator.Initialize()
    drain = simulation.log_drain(sim, root, duration)
    simulator.AdvanceTo(WARM_UP)
    drain.drain()
    return simulator, drain


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--chunk", type=float, default=1.5)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    duration = WARM_UP + args.rounds * args.chunk + 1.0
    sc = load_scenario(None, [f"duration={duration}", *args.set])
    period = 0.003
    forms = {"held": _built(sc, duration)}
    keep = simulation.HELD_FEEDTHROUGH_PORT
    simulation.HELD_FEEDTHROUGH_PORT = ("no_such_port", keep[1])
    try:
        forms["live"] = _built(sc, duration)
    finally:
        simulation.HELD_FEEDTHROUGH_PORT = keep
    us = {name: [] for name in forms}
    for r in range(args.rounds):
        order = list(forms) if r % 2 == 0 else list(forms)[::-1]
        for name in order:
            simulator, drain = forms[name]
            t = simulator.get_context().get_time()
            t0 = time.thread_time()
            simulator.AdvanceTo(t + args.chunk)
            drain.drain()
            us[name].append((time.thread_time() - t0)
                            / (args.chunk / period) * 1e6)
    for name, v in us.items():
        print(f"{name}: median {statistics.median(v):.1f} us per tick; "
              "rounds " + " ".join(f"{x:.0f}" for x in v))
    diff = statistics.median(a - b for a, b in zip(us["held"], us["live"]))
    print(f"median per-round difference held - live: {diff:+.1f} us")


if __name__ == "__main__":
    main()
