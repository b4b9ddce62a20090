"""Where the controller tick's time goes: a pyinstrument profile of one
periodic discrete update per tick over the recorded walking stream.

    pip install pyinstrument
    python benchmarks/profile_tick.py [--diagram fused|multi|simplified]
        [--ticks 3000] [--interval 0.0001]

The profiler's own overhead inflates Python-heavy paths; use it for shares,
`exo-drake bench` for times.
"""

import argparse
import sys

from exo_drake.benchmarking import DiagramTicker, walking_stream
from exo_drake.controllers import (make_simplified_controller,
                                   make_wecc_controller)
from exo_drake.params import load_params


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--diagram", choices=("fused", "multi", "simplified"),
                    default="fused")
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--interval", type=float, default=1e-4)
    args = ap.parse_args()
    try:
        from pyinstrument import Profiler
    except ImportError:
        sys.exit("profile_tick.py needs pyinstrument: pip install pyinstrument")
    params = load_params()
    stream = walking_stream(params, args.ticks)
    make = {"fused": lambda: make_wecc_controller(params, fused=True),
            "multi": lambda: make_wecc_controller(params),
            "simplified": lambda: make_simplified_controller(params)}
    ticker = DiagramTicker(make[args.diagram](), period=params.control_period)
    for k in range(100):  # warm up
        ticker(stream.tick(k))
    prof = Profiler(interval=args.interval)
    prof.start()
    for k in range(stream.n):
        ticker(stream.tick(k))
    prof.stop()
    print(prof.output_text(unicode=True, color=False))


if __name__ == "__main__":
    main()
