"""Where a trial's memory goes: resident memory (``VmRSS``) and its
high-water mark (``VmHWM``) of one process after each import group and
each phase of ``run_simulation`` (build, run and checkpoints, gathering the
log, the paper basis, the metrics), and the memory of loading each
compiled kernel (docs/performance.md, "A trial's peak memory: the log and
the analysis").

    python benchmarks/trial_memory.py [--duration 65] [--out DIR]
                                      [--kernels jit|aot]

``--kernels aot`` (``$EXO_DRAKE_KERNELS``; built by ``exo-drake kernels
build``): no numba among the imports, no kernel compiled or loaded by it.

The phases are the real ones: the runner's functions are wrapped, not
re-implemented. Memory does not depend on the machine's load.
"""

from __future__ import annotations

import argparse
import importlib
import os
import tempfile


def status() -> dict[str, float]:
    """VmRSS, VmHWM, RssAnon, RssFile of this process [MB]."""
    out = {}
    with open("/proc/self/status") as f:
        for line in f:
            key, _, val = line.partition(":")
            if key in ("VmRSS", "VmHWM", "RssAnon", "RssFile"):
                out[key] = int(val.split()[0]) / 1024.0
    return out


class Table:
    def __init__(self):
        self.last = status()["VmRSS"]
        print(f"{'step':58s} {'adds':>7s} {'VmRSS':>7s} {'VmHWM':>7s}")

    def mark(self, name: str) -> None:
        s = status()
        print(f"{name:58s} {s['VmRSS'] - self.last:+7.1f} {s['VmRSS']:7.1f} "
              f"{s['VmHWM']:7.1f}", flush=True)
        self.last = s["VmRSS"]


IMPORTS = [
    ("NumPy", ["numpy"]),
    ("pydrake plant, systems, geometry",
     ["pydrake.multibody.plant", "pydrake.systems.framework",
      "pydrake.systems.analysis", "pydrake.systems.primitives",
      "pydrake.geometry"]),
    ("numba", ["numba"]),
    ("scipy.interpolate, ndimage, optimize",
     ["scipy.interpolate", "scipy.ndimage", "scipy.optimize"]),
    ("matplotlib", ["matplotlib"]),
    ("pydrake.visualization", ["pydrake.visualization"]),
    ("the rest of exo_drake.runs.simulation", ["exo_drake.runs.simulation"]),
]


def measure_kernel_loads(kernels: list[tuple[str, float]]) -> None:
    """Record in ``kernels`` the VmRSS each numba kernel's load (or
    compilation) adds, its linking module freed."""
    dispatcher = importlib.import_module("numba.core.dispatcher")
    jit_numba = importlib.import_module("exo_drake.dynamics.jit_numba")
    pending: list[tuple[str, float]] = []
    depth = [0]
    compile_ = dispatcher.Dispatcher.compile
    release = getattr(jit_numba, "release_linking_module", None)

    def compile_measured(self, sig):   # a kernel's load (or compilation)
        if depth[0] == 0:
            pending.append((f"{self.py_func.__module__}."
                            f"{self.py_func.__name__}", status()["VmRSS"]))
        depth[0] += 1
        try:
            return compile_(self, sig)
        finally:
            depth[0] -= 1
            if depth[0] == 0 and release is None:   # a version without it
                name, r0 = pending.pop()
                kernels.append((name, status()["VmRSS"] - r0))

    def release_measured(cres):        # ... with its linking module freed
        release(cres)
        name, r0 = pending.pop()
        kernels.append((name, status()["VmRSS"] - r0))

    dispatcher.Dispatcher.compile = compile_measured
    if release is not None:
        jit_numba.release_linking_module = release_measured


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=65.0)
    ap.add_argument("--out", help="run folder (default: a temporary one)")
    ap.add_argument("--kernels", choices=("jit", "aot"), default="jit",
                    help="numba's kernels, or the ahead-of-time module")
    args = ap.parse_args()
    os.environ["EXO_DRAKE_KERNELS"] = args.kernels
    table = Table()
    for name, modules in IMPORTS:
        if name == "numba" and args.kernels == "aot":
            continue
        for m in modules:
            importlib.import_module(m)
        table.mark(name)

    # Imported in the order measured above (the package's own modules
    # last), so each group's memory is its own.
    simulation = importlib.import_module("exo_drake.runs.simulation")
    load_scenario = importlib.import_module(
        "exo_drake.config.scenario").load_scenario
    kernels: list[tuple[str, float]] = []
    if args.kernels == "jit":      # (aot: loaded with the package's modules)
        measure_kernel_loads(kernels)

    def wrap(name, label):
        f = getattr(simulation, name)

        def measured(*a, **k):
            out = f(*a, **k)
            table.mark(label(a, k, out) if callable(label) else label)
            return out
        setattr(simulation, name, measured)

    def ckpt_label(a, k, out):
        return f"write log.npz (simulated to {a[1]['t'][-1]:.1f} s)"

    wrap("build_simulation", "build the closed loop (station, controller, log)")
    wrap("collect_log", "gather the log")
    wrap("add_paper_basis", "the paper basis (offline estimates)")
    wrap("compute_metrics", "the metrics")
    wrap("save_npz", ckpt_label)
    scenario = load_scenario(None, [f"duration={args.duration}"])
    with tempfile.TemporaryDirectory() as tmp:
        simulation.run_simulation(scenario, out_dir=args.out or f"{tmp}/run")
    table.mark("end")
    if args.kernels == "aot":
        return
    print("\nkernels loaded or compiled, linking module freed (VmRSS added):")
    for name, mb in kernels:
        print(f"  {mb:6.1f} MB  {name}")
    print(f"  {sum(mb for _, mb in kernels):6.1f} MB  in all")


if __name__ == "__main__":
    main()
