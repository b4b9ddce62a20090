"""The kernels compiled ahead of time (exo_drake/dynamics/aot.py): a module
built from the same Python functions as numba's kernels, loaded by a process
that never imports numba, giving the same numbers bit for bit; the mode
(``$EXO_DRAKE_KERNELS``) and its errors. A module of a few kernels is built
here (seconds); the whole package's takes about 2 min and is measured by
``exo-drake bench`` (docs/performance.md)."""

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from exo_drake.cli.main import main
from exo_drake.dynamics import KernelModeError, aot, jit, kernel_cache
from exo_drake.runs import aot_compile, cluster

# What a child process computes with the kernels its mode gives it: each
# result as float.hex, so equal means equal bit for bit.
_CHILD = r"""
import _pickle, json, pickle, sys
import numpy as np
from exo_drake.control.blocks import friction, qp_problem
from exo_drake.dynamics import jit
""" + "\n".join(["def hexes(x):",
                 "    return [float(v).hex() for v in np.ravel(x)]"]) + r"""
cfg = friction.FrictionConfig(np.array([0.31, 0.27, 0.35, 0.22]),
                              np.array([0.9, 0.45, 0.8, 0.5]), 0.05)
v = np.array([0.013, -0.4, float("nan"), 1.7])
tau_int = np.array([0.0, 1.25, -3.5, 7.0, -0.125])
out = {
    "friction": hexes(friction.friction_step(cfg, v)),
    "limit": hexes(qp_problem.torque_limit(v[[0, 1, 3, 1]], 80.0, 130.0)),
    "bounds": [hexes(b) for b in qp_problem.acceleration_bounds(
        v[[0, 1, 3, 1]], 3.0, 0.003)],
    "qdd": hexes(qp_problem.desired_acceleration(
        tau_int, np.zeros(5), np.array([1.0, 2.5, 0.75, 2.5, 0.75]))),
    "clip": [hexes(x) for x in qp_problem.clip_command(
        np.array([90.0, -10.0, 200.0, -5.0]), np.array([80.0, 80, 80, 80]))],
    "mode": jit.MODE,
    "classes": sorted(c.__name__ for c in jit.AOT_CLASSES.values()),
    "pickle_restored": pickle.loads is _pickle.loads,
    "numba": sorted(m for m in sys.modules if m.split(".")[0] in
                    ("numba", "llvmlite")),
}
print(json.dumps(out))
"""

# The modules the child imports (and with them every kernel they import).
MODULES = ["exo_drake.control.blocks.friction",
           "exo_drake.control.blocks.qp_problem"]


def _state_path(cache: str) -> str:
    """Where a process whose ``$NUMBA_CACHE_DIR`` is ``cache`` looks for the
    ahead-of-time module of these sources."""
    return os.path.join(cache, kernel_cache.source_hash(), kernel_cache.toolchain(), "aot",
                        os.path.basename(kernel_cache.aot_path()))


def _child(cache, kernels: str, code: str = _CHILD):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache),
           kernel_cache.KERNELS_ENV: kernels}
    return subprocess.run([sys.executable, "-c", code], capture_output=True,
                          text=True, timeout=600, env=env)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A module of the kernels of :data:`MODULES`, built where a child with
    ``$NUMBA_CACHE_DIR`` = the returned folder finds it."""
    cache = tmp_path_factory.mktemp("aot_cache")
    res = aot.build(modules=MODULES, path=_state_path(str(cache)))
    assert res["built"] and os.path.exists(res["path"])
    return cache, res


def test_the_module_gives_numbas_numbers_without_numba(built, tmp_path):
    cache, res = built
    # friction's one kernel and qp_problem's seven (acceleration bounds,
    # clip, closed form, desired acceleration, the tick, its finish, the
    # torque limit)
    assert res["kernels"] == 8
    ahead = _child(cache, "aot")
    assert ahead.returncode == 0, ahead.stderr[-3000:]
    a = json.loads(ahead.stdout.splitlines()[-1])
    assert a["mode"] == "aot" and a["numba"] == []
    # numba's ahead-of-time runtime unpickled the array class once (at the
    # first array a kernel returned), not at every one; Python's own
    # pickle.loads is back in place
    assert a["classes"] == ["ndarray"] and a["pickle_restored"]
    # The same calls with numba's kernels (an empty cache of its own).
    numba_run = _child(tmp_path / "jit_cache", "jit")
    assert numba_run.returncode == 0, numba_run.stderr[-3000:]
    j = json.loads(numba_run.stdout.splitlines()[-1])
    assert j["mode"] == "jit" and "numba" in j["numba"]
    assert j["classes"] == [] and j["pickle_restored"]
    for key in ("friction", "limit", "bounds", "qdd", "clip"):
        assert a[key] == j[key], key
    # and what they compute: eq. (11) at v = 0.013 rad/s, the NaN entry 0
    assert float.fromhex(a["friction"][0]) == pytest.approx(
        0.31 * np.tanh(0.013 / 0.05) + 0.9 * 0.013, rel=1e-15)
    assert float.fromhex(a["friction"][2]) == 0.0


def test_a_built_module_is_not_built_again(built):
    cache, res = built
    again = aot.build(modules=MODULES, path=res["path"])
    assert again == {"path": res["path"], "built": False, "kernels": None,
                     "seconds": again["seconds"]}


def test_a_kernel_missing_from_the_module_stops_the_import(built):
    # fault_or's kernels are not in this module: the import says which
    # kernel and how to build the module, instead of running without it.
    cache, _ = built
    r = _child(cache, "aot", "import exo_drake.control.blocks.fault_or\n")
    assert r.returncode != 0
    last = r.stderr.strip().splitlines()[-1]
    assert "exo_drake.control.blocks.fault_or.fault_bits_core" in last
    assert "not in the ahead-of-time kernels" in last
    assert "exo-drake kernels build" in last


def test_the_mode_and_its_errors(tmp_path, monkeypatch):
    missing = str(tmp_path / "none.so")
    monkeypatch.setattr(kernel_cache, "aot_path", lambda: missing)
    assert kernel_cache.kernel_mode("auto") == "jit" == kernel_cache.kernel_mode("")
    assert kernel_cache.kernel_mode("jit") == "jit"
    with pytest.raises(KernelModeError, match=r"EXO_DRAKE_KERNELS='fast': "
                       r"must be one of auto, jit, aot"):
        kernel_cache.kernel_mode("fast")
    with pytest.raises(KernelModeError, match="exo-drake kernels build"):
        kernel_cache.kernel_mode("aot")
    open(missing, "wb").close()
    assert kernel_cache.kernel_mode("auto") == "aot" == kernel_cache.kernel_mode("aot")
    assert kernel_cache.kernel_mode("jit") == "jit"


def test_a_bad_mode_is_a_one_line_error_of_the_command(tmp_path):
    env = {**os.environ, kernel_cache.KERNELS_ENV: "fast"}
    r = subprocess.run([sys.executable, "-m", "exo_drake.cli.main", "kernels",
                        "status"], capture_output=True, text=True, env=env,
                       timeout=120)
    assert r.returncode == 1
    assert r.stderr.strip() == ("exo-drake kernels: error: "
                                "EXO_DRAKE_KERNELS='fast': must be one of "
                                "auto, jit, aot")


def test_kernels_status_names_the_module_and_the_mode(capsys):
    assert main(["kernels", "status"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"ahead-of-time module: {kernel_cache.aot_path()} (")
    # the suite runs numba's kernels (tests/conftest.py)
    assert out[1] == ("$EXO_DRAKE_KERNELS=jit: this process runs the numba "
                      "kernels")


def test_the_builder_runs_numba(monkeypatch, tmp_path):
    # A process that loaded the module has plain Python core functions,
    # which numba cannot compile into a kernel: it refuses to build.
    monkeypatch.setattr(jit, "MODE", "aot")
    with pytest.raises(RuntimeError, match="compiled by a process in jit "
                       "mode, not aot"):
        aot_compile._compile(str(tmp_path / "x.so"), MODULES)


def test_a_local_clusters_workers_get_the_module_unless_told_otherwise(
        monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(aot, "build", lambda: calls.append(1))
    monkeypatch.setenv(kernel_cache.KERNELS_ENV, "jit")   # the suite's
    cluster.workers_load_compiled_kernels()
    assert calls == []
    monkeypatch.setenv(kernel_cache.KERNELS_ENV, "auto")
    cluster.workers_load_compiled_kernels()
    assert calls == [1]

    def fails():
        raise RuntimeError("compiling the ahead-of-time kernels failed:\nno cc")
    monkeypatch.setattr(aot, "build", fails)
    cluster.workers_load_compiled_kernels()      # the workers keep numba's
    assert capsys.readouterr().err.strip().endswith(
        "the workers use numba's: compiling the ahead-of-time kernels failed:")


def test_a_failed_build_says_why_and_leaves_no_build_folder(tmp_path,
                                                            monkeypatch):
    # A kernel numba cannot compile for its signature (a string for an
    # array): the command's error names numba's typing error; pycc's own
    # build folder (which it leaves behind on a failure) was in the
    # builder's scratch folder, removed, and no module is written.
    (tmp_path / "broken_kernel.py").write_text(
        "from exo_drake.dynamics.jit import C1, F8, kernel\n\n\n"
        "@kernel(C1(F8))\n"
        "def broken(x):\n"
        "    return 'not an array'\n")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    out = tmp_path / "cache" / "x.so"

    def leftovers():
        return {p.name for p in Path(tempfile.gettempdir()).glob(
            "pycc-build-*")}
    before = leftovers()
    with pytest.raises(RuntimeError, match="TypingError"):
        aot.build(modules=["broken_kernel"], path=str(out))
    assert leftovers() == before
    assert not out.exists() and list(out.parent.iterdir()) == []
