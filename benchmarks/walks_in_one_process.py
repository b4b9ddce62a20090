"""Walks in one process, as a worker of ``tune``, ``sweep`` or
``experiment`` runs them: each walk's simulated-loop wall time, the
Diagrams left alive and the resident memory after it, with the finished
Diagrams freed (the code) or kept (``--keep``: ``release_diagram`` made a
no-op, pydrake 1.51.1's behaviour without it; docs/performance.md, "A
worker that runs many walks").

    python benchmarks/walks_in_one_process.py [--walks 10] [--duration 8] [--keep]

Run both forms alternately, in separate processes: the machine's speed
moves by more than the difference of one pair.
"""

from __future__ import annotations

import argparse

import exo_drake.runs.simulation as simulation
from exo_drake.config.scenario import load_scenario
from exo_drake.runs.diagram_release import diagrams_alive
from trial_memory import status


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--walks", type=int, default=10)
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--keep", action="store_true",
                    help="keep every Diagram (release_diagram a no-op)")
    a = ap.parse_args()
    if a.keep:
        simulation.release_diagram = lambda diagram: None
    sc = load_scenario(None, [f"duration={a.duration!r}"])
    print(f"{'kept' if a.keep else 'freed'}: {a.walks} walks of "
          f"{a.duration:g} s in one process")
    print("walk  loop wall [s]  Diagrams alive  VmRSS [MB]")
    for i in range(a.walks):
        r = simulation.run_simulation(sc)
        wall = r.wall_time
        del r
        print(f"{i + 1:4d}  {wall:13.2f}  {diagrams_alive():14d}  "
              f"{status()['VmRSS']:10.1f}", flush=True)


if __name__ == "__main__":
    main()
