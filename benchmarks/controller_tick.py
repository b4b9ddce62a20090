"""Controller tick timings only (no simulation): the WECC fast path, the
WECC multi-system Diagram, the rebuilt-QP reference and the simplified
controller (fused and multi-system) over the recorded walking stream.

    python benchmarks/controller_tick.py [--ticks 6000]

(`exo-drake bench` runs this plus the closed-loop real-time factor and the
peak-memory trial and writes bench.json.)
"""

import argparse

from exo_drake.runs.bench import (DiagramTicker, stream_statistics, summary,
                                  time_ticks, walking_stream)
from exo_drake.reference.virtual_mass_qp import RebuiltSolver
from exo_drake.control.factory import (ControllerConfig,
                                       make_simplified_controller,
                                       make_wecc_controller)
from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.config.params import load_params


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=6000)
    args = ap.parse_args()
    params = load_params()
    stream = walking_stream(params, args.ticks)
    wbd = WholeBodyDynamics(params)
    makers = {
        "WECC fused (fast path)":
            lambda: make_wecc_controller(params, dynamics=wbd),
        "WECC multi-system Diagram":
            lambda: make_wecc_controller(
                params, ControllerConfig(form="diagram"), dynamics=wbd),
        "WECC fused, QP rebuilt":
            lambda: make_wecc_controller(params, solver=RebuiltSolver(),
                                         dynamics=wbd),
        "simplified fused": lambda: make_simplified_controller(params),
        "simplified Diagram":
            lambda: make_simplified_controller(params, ControllerConfig(
                kind="simplified", form="diagram")),
    }
    print(stream_statistics(params, stream))
    print(f"{'tick [µs]':<28s} {'median':>8s} {'p99':>8s} {'max':>8s}")
    for name, make in makers.items():
        t = summary(time_ticks(DiagramTicker(make(),
                                             period=params.control_period),
                               stream))
        print(f"{name:<28s} {t['median']:8.1f} {t['p99']:8.1f} "
              f"{t['max']:8.1f}")


if __name__ == "__main__":
    main()
