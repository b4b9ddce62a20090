"""The memory allocator a walk runs on: gperftools' tcmalloc in place of
glibc's ``malloc`` when it is installed (Debian's ``libtcmalloc-minimal4``).

Drake's discrete MultibodyPlant allocates and frees SAP's problem, its
model and its contexts at every step; with glibc's allocator that is about
a fifth of the plant step's samples (docs/performance.md, "A cheaper plant
step"), and tcmalloc's thread caches take most of it away (the bare plant
≈ 1.4x faster, a closed loop ≈ 1.15-1.2x: "The allocator",
docs/performance.md). The arithmetic is the same: every log array equal.

An allocator is chosen before a process starts, so it reaches a walk two
ways: the ``exo-drake`` commands that step a Simulator start themselves
again, once, with ``LD_PRELOAD`` naming the library
(:func:`reexec_with_allocator`), and a local Dask cluster spawns its
workers with it (:func:`preload_environ`, ``runs/cluster.py``).
``$EXO_DRAKE_MALLOC`` picks: ``auto`` (the default: tcmalloc where the
library is found, else the system's), ``tcmalloc`` (an error where it is
not), ``system`` (no preload). Standard library only: the command line
reads it before anything heavy is imported.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from pathlib import Path

MALLOC_ENV = "EXO_DRAKE_MALLOC"
MALLOC_CHOICES = ("auto", "tcmalloc", "system")
# set in the environment of the process started again: it never starts
# itself a second time (a preload the loader refused included)
REEXEC_MARK = "EXO_DRAKE_MALLOC_STARTED"
TCMALLOC_SONAME = "libtcmalloc_minimal.so.4"
_SEARCH_DIRS = ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu",
                "/usr/lib64", "/usr/lib", "/usr/local/lib")


class AllocatorError(RuntimeError):
    """``$EXO_DRAKE_MALLOC`` asks for what this machine cannot give (a
    value other than auto, tcmalloc or system; tcmalloc not installed)."""


def requested(value: str | None = None) -> str:
    """``$EXO_DRAKE_MALLOC`` (``value``), checked: auto, tcmalloc or
    system."""
    v = (os.environ.get(MALLOC_ENV, "") if value is None else value) or "auto"
    if v not in MALLOC_CHOICES:
        raise AllocatorError(f"${MALLOC_ENV}={v!r}: must be one of "
                             f"{', '.join(MALLOC_CHOICES)}")
    return v


def find_tcmalloc() -> str | None:
    """The path of tcmalloc's shared library (the environment's own lib
    folder first, a conda one say, then the system's), or None."""
    dirs = (str(Path(sys.prefix) / "lib"), *_SEARCH_DIRS)
    for d in dirs:
        p = os.path.join(d, TCMALLOC_SONAME)
        if os.path.exists(p):
            return p
    if sys.platform.startswith("linux"):
        name = ctypes.util.find_library("tcmalloc_minimal")
        if name:
            return name
    return None


def preload_path(value: str | None = None) -> str | None:
    """The library to preload for ``$EXO_DRAKE_MALLOC`` (``value``): the
    tcmalloc found for auto and tcmalloc, None for system or on a machine
    without it (auto). Linux only (``LD_PRELOAD``)."""
    choice = requested(value)
    if choice == "system":
        return None
    if not sys.platform.startswith("linux"):
        if choice == "tcmalloc":
            raise AllocatorError(f"${MALLOC_ENV}=tcmalloc: Linux only "
                                 f"(LD_PRELOAD), this is {sys.platform}")
        return None
    path = find_tcmalloc()
    if path is None and choice == "tcmalloc":
        raise AllocatorError(
            f"${MALLOC_ENV}=tcmalloc: {TCMALLOC_SONAME} not found; install "
            "it (Debian: apt-get install libtcmalloc-minimal4) or set "
            f"${MALLOC_ENV}=auto")
    return path


def in_use() -> str:
    """The allocator this process runs on: ``tcmalloc`` if its library is
    mapped (/proc/self/maps), else ``system``."""
    try:
        with open("/proc/self/maps", encoding="utf-8",
                  errors="replace") as f:
            maps = f.read()
    except OSError:
        return "system"
    return "tcmalloc" if "libtcmalloc" in maps else "system"


def with_preload(environ: dict[str, str], path: str) -> dict[str, str]:
    """``environ`` with ``path`` first in ``LD_PRELOAD`` (once; what was
    preloaded before kept after it)."""
    out = dict(environ)
    rest = [p for p in out.get("LD_PRELOAD", "").replace(":", " ").split()
            if p and p != path]
    out["LD_PRELOAD"] = " ".join([path, *rest])
    return out


def preload_environ(value: str | None = None) -> dict[str, str]:
    """The variables a new process needs to run on the allocator of
    ``$EXO_DRAKE_MALLOC`` (``value``): ``{"LD_PRELOAD": ...}``, or {} for
    the system's (the Dask workers' ``pre-spawn-environ``,
    runs/cluster.py)."""
    path = preload_path(value)
    if path is None:
        return {}
    return {"LD_PRELOAD": with_preload(dict(os.environ), path)["LD_PRELOAD"]}


def reexec_with_allocator() -> None:
    """Start this process again, the same command line, on tcmalloc, if
    ``$EXO_DRAKE_MALLOC`` asks for it, the library is found and this process
    does not run on it yet; otherwise return. Once per command: the new
    process carries :data:`REEXEC_MARK` and returns here whatever its
    loader did with the preload. For the ``exo-drake`` entry point only
    (``sys.orig_argv``): a library caller or a test calling ``main(argv)``
    is never replaced."""
    path = preload_path()       # checks the value first, whatever runs
    if path is None or os.environ.get(REEXEC_MARK) or in_use() == "tcmalloc":
        return
    env = with_preload(dict(os.environ), path)
    env[REEXEC_MARK] = "1"
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(sys.executable, [sys.executable, *sys.orig_argv[1:]], env)
