"""The numba cache of the package's kernels (exo_drake/dynamics/jit.py) is
keyed by content: its folder follows the package's sources (numba keys a
cached kernel only by its own file, so a kernel inlining a ``core`` function
of another file -- the fused WECC tick inlines the conditioning step -- must
not load code compiled before that file changed), and nothing in it depends
on where the package lies, so another checkout of the same sources loads the
kernels instead of compiling them; two processes never compile the same
kernel at once."""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numba

import exo_drake
from exo_drake.control.blocks import qp_problem
from exo_drake.dynamics import kernel_cache
from exo_drake.dynamics import kernels


def test_cache_dir_is_keyed_by_the_kernels_sources(tmp_path):
    pkg = Path(exo_drake.__file__).parent
    assert Path(kernel_cache.CACHE_DIR).parts[-2:] == (kernel_cache.source_hash(),
                                                kernel_cache.toolchain())
    # numba's own setting (other packages' kernels) is left as it was.
    assert numba.config.CACHE_DIR == os.environ.get("NUMBA_CACHE_DIR", "")
    copy = tmp_path / "pkg"
    shutil.copytree(pkg, copy, ignore=shutil.ignore_patterns("__pycache__"))
    h0 = kernel_cache.source_hash(copy)
    assert h0 == kernel_cache.source_hash(pkg) and len(h0) == 16
    # One byte in a file other than the kernel's own changes the key.
    f = copy / "control" / "blocks" / "estimate_conditioning.py"
    f.write_text(f.read_text() + "\n")
    assert kernel_cache.source_hash(copy) != h0
    h1 = kernel_cache.source_hash(copy)
    # A module imported by a kernel's module (ports.py: fault bits, port
    # sizes) changes it too; the CLI's commands, which no kernel reaches,
    # do not (editing them keeps the compiled kernels).
    f = copy / "ports.py"
    f.write_text(f.read_text() + "\n")
    assert kernel_cache.source_hash(copy) != h1
    h2 = kernel_cache.source_hash(copy)
    f = copy / "cli" / "simulate.py"
    f.write_text(f.read_text() + "\n")
    assert kernel_cache.source_hash(copy) == h2
    sources = {p.relative_to(copy).as_posix()
               for p in kernel_cache.kernel_sources(copy)}
    assert {"dynamics/jit.py", "dynamics/jit_numba.py",
            "runs/aot_compile.py",
            "control/blocks/qp_problem.py",
            "control/fused/wecc.py", "config/params.py", "ports.py"} <= sources
    assert "cli/main.py" not in sources
    assert "runs/simulation.py" not in sources
    # The LCM status decoder uses a helper of jit.py but defines no kernel
    # and no kernel's module imports it: editing it keeps the kernels.
    assert "hardware/decoder.py" not in sources
    f = copy / "hardware" / "decoder.py"
    f.write_text(f.read_text() + "\n")
    assert kernel_cache.source_hash(copy) == h2


def _state(base: Path, name: str, used: float, toolchains=("tc",)) -> Path:
    d = base / name
    for t in toolchains:
        (d / t / "control").mkdir(parents=True)
        (d / t / "control" / "k.nbi").write_bytes(b"x")
        lock = d / t / "compile.lock"
        lock.touch()
        os.utime(lock, (used, used))
    return d


def test_old_source_states_are_pruned_the_newest_kept(tmp_path):
    # Ten old states used at t = 1000 ... 10000 s, the current one, and a
    # folder of another name (numba's own caches may share NUMBA_CACHE_DIR).
    names = [f"{i:016x}" for i in range(10)]
    for i, n in enumerate(names):
        _state(tmp_path, n, 1000.0 * (i + 1), ("tc", "tc2") if i == 9 else ("tc",))
    current = "f" * 16
    _state(tmp_path, current, 0.0)          # oldest stamp, yet kept
    (tmp_path / "site-packages_numba").mkdir()
    deleted = kernel_cache.prune_states(str(tmp_path), current, keep=4)
    left = sorted(p.name for p in tmp_path.iterdir())
    # keep = 4: the current state and the 3 most recently used others.
    assert left == sorted([current, names[7], names[8], names[9],
                           "site-packages_numba"])
    assert len(deleted) == 7


def test_a_state_in_use_by_another_process_is_not_pruned(tmp_path):
    old = _state(tmp_path, "0" * 16, 1.0)
    _state(tmp_path, "1" * 16, 2.0)
    # Another process holds the oldest state's lock (loading its kernels).
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import fcntl, os, sys, time\n"
         "fd = os.open(sys.argv[1], os.O_RDWR)\n"
         "fcntl.flock(fd, fcntl.LOCK_EX)\n"
         "print('held', flush=True)\n"
         "time.sleep(30)\n", str(old / "tc" / "compile.lock")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert kernel_cache.prune_states(str(tmp_path), "2" * 16, keep=1) == [
            str(tmp_path / ("1" * 16))]
        assert old.is_dir()
    finally:
        holder.kill()
        holder.wait()
    assert kernel_cache.prune_states(str(tmp_path), "2" * 16, keep=1) == [str(old)]



# A process that imports the package from the folder argv[1], optionally
# waits until argv[3] processes have reached the same point (files in the
# folder argv[2]: they then ask for the kernel at the same moment), calls
# one kernel (eqs. 25-26's torque limit) and prints numba's own counters
# of its dispatcher: a cache hit is a load, a miss a compilation.
_PROBE = """
import json, os, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
import exo_drake
from exo_drake.control.blocks import qp_problem
if len(sys.argv) > 2:
    open(os.path.join(sys.argv[2], str(os.getpid())), "w").close()
    while len(os.listdir(sys.argv[2])) < int(sys.argv[3]):
        time.sleep(0.01)
tau = qp_problem.torque_limit(np.array([0.0, 1.0, 4.0, -5.0]), 80.0, 200.0)
stats = qp_problem.torque_limit.dispatcher.stats
print(json.dumps({"package": exo_drake.__file__, "tau": tau.tolist(),
                  "hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values()),
                  "cache_path": stats.cache_path}))
"""


def _copy_package(dest: Path) -> Path:
    dest.mkdir(parents=True)
    shutil.copytree(Path(exo_drake.__file__).parent, dest / "exo_drake",
                    ignore=shutil.ignore_patterns("__pycache__"))
    return dest


def _probe(env, *args):
    return subprocess.Popen([sys.executable, "-c", _PROBE, *map(str, args)],
                            env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _result(proc) -> dict:
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-2000:]
    return json.loads(out.strip().splitlines()[-1])


def test_a_copy_at_another_path_loads_the_compiled_kernel(tmp_path):
    """The cache is keyed by content: a second checkout of the same sources
    (another folder, other modification times) loads the first one's
    compiled kernel instead of compiling it again; an edit of the kernel's
    module compiles anew."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    a, b = _copy_package(tmp_path / "a"), _copy_package(tmp_path / "b")
    first = _result(_probe(env, a))
    assert first["package"].startswith(str(a))
    # P_max / max(|q̇|, P_max / τ_max) = min(τ_max, P_max / |q̇|).
    assert first["tau"] == [80.0, 80.0, 50.0, 40.0]
    assert (first["hits"], first["misses"]) == (0, 1)
    src = b / "exo_drake" / "control" / "blocks" / "qp_problem.py"
    os.utime(src, (1e9, 1e9))                 # a checkout's own mtime
    second = _result(_probe(env, b))
    assert second["package"].startswith(str(b))
    assert (second["hits"], second["misses"]) == (1, 0)
    assert second["cache_path"] == first["cache_path"]
    assert second["tau"] == first["tau"]
    # Not merely the path: a changed module is compiled, in its own folder.
    src.write_text(src.read_text() + "\n# edited\n")
    edited = _result(_probe(env, b))
    assert (edited["hits"], edited["misses"]) == (0, 1)
    assert edited["cache_path"] != first["cache_path"]


def test_two_processes_asking_at_once_compile_the_kernel_once(tmp_path):
    """Two fresh processes (two checkouts) that need the same kernel at the
    same moment, as an experiment's workers at their first trial: the
    compile lock makes one compile it and the other load it."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    barrier = tmp_path / "barrier"
    barrier.mkdir()
    procs = [_probe(env, _copy_package(tmp_path / name), barrier, 2)
             for name in ("a", "b")]
    results = [_result(p) for p in procs]
    assert sorted((r["hits"], r["misses"]) for r in results) == [(0, 1),
                                                                 (1, 0)]


# A process that imports the package from argv[1], takes the compile lock
# named argv[2] (as a process compiling that function holds it), says so and
# holds it until its stdin has a line.
_HOLD = """
import sys
sys.path.insert(0, sys.argv[1])
from exo_drake.dynamics import kernel_cache
with kernel_cache.compile_lock(sys.argv[2]):
    print("held", flush=True)
    sys.stdin.readline()
"""


def _holder(env, pkg: Path, name: str):
    proc = subprocess.Popen([sys.executable, "-c", _HOLD, str(pkg), name],
                            env=env, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def _release(proc) -> None:
    proc.communicate("\n", timeout=60)
    assert proc.returncode == 0


def test_a_kernel_waits_for_its_own_lock_and_no_other(tmp_path):
    """The lock is one function's (its cache index), not the whole cache's:
    while another process compiles a different function, a kernel loads at
    once (two test workers, or two experiment workers on different
    conditions, compile side by side); while another holds the kernel's
    own lock, it waits for it."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    pkg = _copy_package(tmp_path / "a")
    assert (_result(_probe(env, pkg))["misses"]) == 1     # compiled once
    own = kernel_cache.lock_name(qp_problem.torque_limit.dispatcher.py_func)
    other = kernel_cache.lock_name(kernels.chain_core.py_func)
    assert own == "exo_drake.control.blocks.qp_problem.torque_limit_core-" \
        + str(qp_problem.torque_limit.dispatcher.py_func.__code__.co_firstlineno)
    holder = _holder(env, pkg, other)
    try:
        loaded = _result(_probe(env, pkg))
    finally:
        _release(holder)
    assert (loaded["hits"], loaded["misses"]) == (1, 0)
    holder = _holder(env, pkg, own)
    barrier = tmp_path / "barrier"
    barrier.mkdir()
    probe = _probe(env, pkg, barrier, 1)
    try:
        deadline = time.monotonic() + 120
        while not any(barrier.iterdir()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert any(barrier.iterdir()), "the probe never reached its call"
        # Loading a cached kernel takes well under 0.1 s: still running
        # 2 s later, the probe waits for the lock.
        time.sleep(2.0)
        assert probe.poll() is None
    finally:
        _release(holder)
    waited = _result(probe)
    assert (waited["hits"], waited["misses"]) == (1, 0)


# Records every compile lock a process takes, with the locks it already
# held, while it builds the whole-body model and calls the closed-chain QP's
# ankle terms: kernels of the planar recursion, whose non-inlined core
# functions (planar_flight_core, chain_core, point_terms_core) they call.
_NESTED = """
import contextlib, json
import numpy as np
from exo_drake.dynamics import kernel_cache
from exo_drake.dynamics.kernels import ankle_terms
from exo_drake.config.params import load_params
from exo_drake.dynamics.whole_body import WholeBodyDynamics
taken = []
lock = kernel_cache.compile_lock

@contextlib.contextmanager
def recording(name):
    with lock(name):
        taken.append([name, sorted(kernel_cache._HELD)])
        yield

kernel_cache.compile_lock = recording
wbd = WholeBodyDynamics(load_params())
ankle_terms(wbd.planar, np.zeros(5), np.zeros(5))
print(json.dumps(taken))
"""


def test_a_non_inlined_core_compiles_under_its_own_lock_inside_its_kernels(
        tmp_path):
    """numba compiles a non-inlined core function while it types the kernel
    that calls it; the core has a cache index of its own, which several
    kernels' compilations share, so it takes its own lock, inside the
    kernel's and in call order (so no two processes wait on each other).
    With an empty cache: the planar recursion's kernels compile."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", _NESTED], capture_output=True,
                         text=True, timeout=600, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    taken = json.loads(out.stdout.splitlines()[-1])
    names = [n for n, _ in taken]
    assert len(names) == len(set(names))       # each compiled once
    held = dict(taken)

    def name(core):
        return kernel_cache.lock_name(getattr(kernels, core).py_func)
    # The kernels (called from Python) alone; stance_set_core's
    # compilation compiles planar_flight_core, which compiles chain_core.
    for k in ("stance_set_core", "ankle_terms_core", "blend_core"):
        assert held[name(k)] == [name(k)]
    assert held[name("planar_flight_core")] == sorted(
        [name("stance_set_core"), name("planar_flight_core")])
    assert held[name("chain_core")] == sorted(
        [name("stance_set_core"), name("planar_flight_core"),
         name("chain_core")])
