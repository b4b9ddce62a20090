"""`exo-drake kernels build|status`: the numeric kernels compiled ahead of
time (:mod:`exo_drake.dynamics.aot`).

``build`` compiles every kernel of the package into one extension module
for this state of the sources, in the kernels' cache folder (about 2 min,
once; a second build waits for the first). From then on every process of
this checkout, or of another with the same sources, loads it without
importing numba (``$EXO_DRAKE_KERNELS=auto``, the default): a 65 s trial
takes about 100 MB less memory and a new experiment worker starts without
compiling (docs/performance.md). ``status`` prints where the module is and
which kernels a process would run.
"""

from __future__ import annotations

import argparse
import os

from exo_drake.dynamics import aot, jit, kernel_cache


def run(args: argparse.Namespace) -> int:
    if args.action == "build":
        res = aot.build(force=args.force)
        if res["built"]:
            print(f"compiled {res['kernels']} kernels ahead of time in "
                  f"{res['seconds']:.0f} s: {res['path']}")
        else:
            print(f"already built: {res['path']}")
        return 0
    path = kernel_cache.aot_path()
    print(f"ahead-of-time module: {path} "
          f"({'built' if os.path.exists(path) else 'not built'})")
    print(f"${kernel_cache.KERNELS_ENV}="
          f"{os.environ.get(kernel_cache.KERNELS_ENV) or 'auto'}: this process runs "
          f"the {'ahead-of-time' if jit.MODE == 'aot' else 'numba'} kernels")
    return 0
