"""The kernels compiled ahead of time into one extension module.

A process that runs a walk with numba imports numba and LLVM and loads
every kernel's machine code through them: 62 MB of imports and 49 MB of
loading in a 65 s trial (docs/performance.md, "A trial's peak memory").
Built once per state of the kernels' sources with numba's ahead-of-time
compiler (``numba.pycc``), the same kernels load as one extension module
without numba (:mod:`exo_drake.dynamics.jit`, ``$EXO_DRAKE_KERNELS``).
The module is built in a process of its own that compiles with numba
(:mod:`exo_drake.runs.aot_compile`), once: a second builder waits for
the first and finds it done. This module imports neither.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from exo_drake.dynamics import kernel_cache

BUILD_LOCK = "aot-build"


def kernel_modules(root: Path = kernel_cache.ROOT) -> list[str]:
    """The package's modules that define kernels (and the modules they
    import): :func:`~exo_drake.dynamics.kernel_cache.kernel_sources` as names."""
    names = []
    for path in kernel_cache.kernel_sources(root):
        parts = path.relative_to(root.parent).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__"
                              else parts))
    return names


def build(*, force: bool = False, modules: list[str] | None = None,
          path: str | None = None) -> dict:
    """Build the ahead-of-time module of this state of the sources (at
    :func:`~exo_drake.dynamics.kernel_cache.aot_path`, or ``path``) unless it
    exists; ``modules`` (default: all that define kernels) for a module of
    some kernels only. Returns ``{"path", "built", "seconds",
    "kernels"}``."""
    path = path or kernel_cache.aot_path()
    t0 = time.perf_counter()
    with kernel_cache.compile_lock(BUILD_LOCK):
        if os.path.exists(path) and not force:
            return {"path": path, "built": False, "kernels": None,
                    "seconds": time.perf_counter() - t0}
        os.makedirs(os.path.dirname(path), exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path),
                                   suffix=".building")
        os.close(fd)
        try:
            # numba.pycc's build folder in a scratch folder of ours: pycc
            # leaves its own behind when a kernel fails to compile.
            with tempfile.TemporaryDirectory(prefix="exo-drake-aot-") as tdir:
                env = {**os.environ, kernel_cache.KERNELS_ENV: "jit",
                       "TMPDIR": tdir}
                proc = subprocess.run(
                    [sys.executable, "-m", "exo_drake.runs.aot_compile", tmp,
                     *(modules or kernel_modules())],
                    env=env, capture_output=True, text=True)
            if proc.returncode != 0:
                raise RuntimeError("compiling the ahead-of-time kernels "
                                   "failed:\n" + proc.stderr[-4000:])
            os.replace(tmp, path)   # whole or not at all
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return {"path": path, "built": True,
            "kernels": int(proc.stdout.split()[-1]),
            "seconds": time.perf_counter() - t0}
