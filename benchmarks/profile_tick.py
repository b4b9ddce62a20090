"""Where the controller tick's time goes: a pyinstrument profile of one
periodic discrete update per tick over the recorded walking stream.

    pip install pyinstrument
    python benchmarks/profile_tick.py
        [--diagram fused|diagram|simplified|simplified-diagram]
        [--ticks 3000] [--interval 0.0001]

The profiler's own overhead inflates Python-heavy paths; use it for shares,
`exo-drake bench` for times.
"""

import argparse
import sys

from exo_drake.runs.bench import DiagramTicker, walking_stream
from exo_drake.control.factory import ControllerConfig, make_controller
from exo_drake.config.params import load_params


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--diagram", choices=("fused", "diagram", "simplified",
                                          "simplified-diagram"),
                    default="fused")
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--interval", type=float, default=1e-4)
    args = ap.parse_args()
    try:
        from pyinstrument import Profiler  # noqa: PLC0415  (optional: not a dependency)
    except ImportError:
        sys.exit("profile_tick.py needs pyinstrument: pip install pyinstrument")
    params = load_params()
    stream = walking_stream(params, args.ticks)
    kind, _, form = args.diagram.partition("-")
    cfg = (ControllerConfig(kind="simplified", form=form or "fused")
           if kind == "simplified" else ControllerConfig(form=args.diagram))
    ticker = DiagramTicker(make_controller(cfg, params),
                           period=params.control_period)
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
