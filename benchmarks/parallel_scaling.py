"""How the machine's cores scale for the simulation: one process alone, then
``--processes`` at once, each simulating ``--duration`` s of the bare plant or
the default WECC closed loop; alternating, ``--rounds`` times.

    python benchmarks/parallel_scaling.py [--loop bare|wecc] [--duration 15]
        [--rounds 2] [--processes 2]

Prints each process's real-time factor (``AdvanceTo`` alone, build outside)
and the throughput of the processes together in units of one process alone:
what ``exo-drake experiment --jobs N`` can gain on this machine.
"""

import argparse
import json
import subprocess
import sys
import time

from pydrake.systems.analysis import Simulator

from exo_drake.runs.bench import bare_plant_realtime_factor
from exo_drake.runs.simulation import build_simulation
from exo_drake.config.scenario import load_scenario


def realtime_factor(loop: str, duration: float) -> float:
    """Simulated / wall seconds of one run of ``loop`` in this process."""
    s = load_scenario(None, [f"duration={duration}"])
    if loop == "bare":
        return bare_plant_realtime_factor(s)
    sim = build_simulation(s)
    simulator = Simulator(sim.diagram)
    sim.station.set_initial_state(simulator.get_mutable_context(), 0.0)
    simulator.Initialize()
    t0 = time.perf_counter()
    simulator.AdvanceTo(duration)
    return duration / (time.perf_counter() - t0)


def _at_once(n: int, loop: str, duration: float) -> list[float]:
    cmd = [sys.executable, __file__, "--child", "--loop", loop,
           "--duration", str(duration)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True)
             for _ in range(n)]
    out = [p.communicate()[0] for p in procs]
    if any(p.returncode for p in procs):
        raise RuntimeError(f"a {loop} run failed")
    return [json.loads(o.strip().splitlines()[-1]) for o in out]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loop", choices=("bare", "wecc"), default="bare")
    ap.add_argument("--duration", type=float, default=15.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(realtime_factor(args.loop, args.duration)))
        return 0
    if args.rounds < 1 or args.processes < 2 or not args.duration > 0:
        ap.error("--rounds must be >= 1, --processes >= 2, --duration > 0")
    for r in range(args.rounds):
        one = _at_once(1, args.loop, args.duration)[0]
        many = _at_once(args.processes, args.loop, args.duration)
        print(f"{args.loop} round {r + 1}: alone {one:.2f}x; "
              f"{args.processes} at once "
              + ", ".join(f"{x:.2f}x" for x in many)
              + f" -> throughput {sum(many) / one:.2f} of one process",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
