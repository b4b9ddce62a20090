"""The compiler of the ahead-of-time kernels (:mod:`exo_drake.dynamics.aot`
runs it): ``python -m exo_drake.runs.aot_compile OUT MODULE...`` imports
the modules with numba's kernels and compiles every kernel they define,
from the same Python functions and for the same signatures, into one
extension module with numba's ahead-of-time compiler (``numba.pycc``);
prints how many. Here, on the floor of the runs, because it imports the
kernels' modules of every floor below (tests/test_layering.py follows
them: :func:`exo_drake.dynamics.aot.kernel_modules`)."""

from __future__ import annotations

import importlib
import os
import sys
import warnings

from exo_drake.dynamics import jit, kernel_cache
from exo_drake.dynamics.jit_numba import to_numba

with warnings.catch_warnings():
    # numba.pycc warns of its pending deprecation when imported (numba
    # 0.57 and later); numba 0.68 has no other ahead-of-time compiler.
    warnings.simplefilter("ignore")
    from numba.pycc import CC

# The module's code is for the architecture's generic CPU (x86-64 here):
# the cache folder can be shared between machines, and without fast-math
# flags the results are those of numba's code for this CPU, bit for bit
# (tests/test_aot.py; docs/performance.md).
TARGET_CPU = ""


def _compile(out: str, modules: list[str]) -> int:
    """Import ``modules`` with numba and compile every kernel they define
    into the extension module ``out``; returns how many. Runs in the
    builder's own process (``jit`` mode: the kernels' core functions are
    numba's dispatchers)."""
    if jit.MODE != "jit":
        raise RuntimeError("the ahead-of-time kernels are compiled by a "
                           f"process in jit mode, not {jit.MODE}")
    for name in modules:
        importlib.import_module(name)
    cc = CC(kernel_cache.AOT_MODULE)
    cc.target_cpu = TARGET_CPU
    cc.output_dir = os.path.dirname(out)
    cc.output_file = os.path.basename(out)
    seen: dict[str, object] = {}
    for name, py, signature in jit.KERNELS:
        if name in seen:
            if seen[name] != signature:
                raise RuntimeError(f"{name}: two kernels of one function")
            continue
        seen[name] = signature
        cc.export(kernel_cache.aot_name(name), to_numba(signature))(py)
    cc.compile()
    return len(seen)


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        sys.exit("usage: python -m exo_drake.runs.aot_compile OUT MODULE...")
    print(_compile(argv[0], argv[1:]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
