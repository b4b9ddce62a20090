"""A trial's log and its peak memory (docs/performance.md, "A trial's peak
memory: the log and the analysis" and "A trial without numba", issue 27):
the log leaves the sink as the walk runs and exists once, and the simulator
is released before the analysis."""

import sys

import numpy as np

from exo_drake.config.scenario import load_scenario
import exo_drake.runs.simulation as simulation


def _root(a: np.ndarray) -> np.ndarray:
    """The array at the root of ``a``'s ``base`` chain."""
    while isinstance(a.base, np.ndarray):
        a = a.base
    return a


def test_the_log_leaves_the_sink_as_the_walk_runs_and_exists_once(
        tmp_path, monkeypatch):
    # 0.6 s, a checkpoint every 0.25 s: two checkpoints (t = 0.25, 0.5) and
    # the final write. The sink's rows are moved into one block after every
    # 0.25 s chunk and the sink cleared: it never holds more than a chunk's
    # 84 ticks (not the walk's 201), and every array of the checkpoints and
    # of the final log but q and v (stacked from two signals each) is a
    # view of that one block (the times one of their own), which owns its
    # memory and outlives the simulator: no second copy of 58 values per
    # tick. A checkpoint holds the final log's rows.
    writes, held = [], []
    save = simulation.save_npz
    drain_ = simulation.LogDrain.drain

    def recording_drain(self):
        held.append(self._log.num_samples())
        return drain_(self)

    def recording_save(path, arrays):
        n = len(arrays["t"])
        ck = tmp_path / f"checkpoint_{len(writes)}.npz"
        save(ck, arrays)
        writes.append((n, ck, {k: id(_root(v)) for k, v in arrays.items()}))
        save(path, arrays)

    monkeypatch.setattr(simulation.LogDrain, "drain", recording_drain)
    monkeypatch.setattr(simulation, "save_npz", recording_save)
    s = load_scenario(None, ["duration=0.6"])
    r = simulation.run_simulation(s, out_dir=tmp_path / "run", checkpoint_s=0.25)
    assert [n for n, _, _ in writes] == [84, 167, 201]   # ticks at 3 ms, t = 0
    assert max(held) == 84 and sum(held) == 201
    logged = set(writes[0][2]) - {"q", "v", "t"}   # the final write adds the
    for n, ck, roots in writes:                     # paper basis's arrays
        block = {k: b for k, b in roots.items() if k in logged}
        assert len(set(block.values())) == 1
        assert roots["q"] != roots["tau_int_true"] != roots["t"]
        saved = np.load(ck)
        for key in saved.files:
            np.testing.assert_array_equal(saved[key], r.log[key][:n])
    assert _root(r.log["tau_int_true"]).flags.owndata
    final = np.load(tmp_path / "run" / "log.npz")
    assert set(final.files) == set(r.log)
    for key in final.files:
        np.testing.assert_array_equal(final[key], r.log[key])


def test_the_simulator_is_released_before_the_analysis(tmp_path, monkeypatch):
    # The analysis (paper basis, metrics) is the trial's peak; the simulator
    # and its context (the log sink's buffer, a second copy of the log)
    # must be gone by then: at compute_metrics, the run's Simulator has
    # been destroyed. The metrics are those of the same run as before.
    events = []

    class TrackedSimulator(simulation.Simulator):
        def __del__(self):
            events.append("simulator destroyed")

    metrics = simulation.compute_metrics

    def recording_metrics(*args, **kwargs):
        events.append("compute_metrics")
        return metrics(*args, **kwargs)

    monkeypatch.setattr(simulation, "Simulator", TrackedSimulator)
    monkeypatch.setattr(simulation, "compute_metrics", recording_metrics)
    s = load_scenario(None, ["duration=0.3"])
    r = simulation.run_simulation(s, out_dir=tmp_path)
    assert events == ["simulator destroyed", "compute_metrics"]
    assert len(r.log["t"]) == 101 and r.metrics["interrupted"] is False


def _loaded_kernels() -> dict:
    """name -> the numba dispatcher of every :func:`~exo_drake.dynamics.jit.
    kernel` of the package this process has compiled or loaded."""
    out = {}
    for mod_name, mod in list(sys.modules.items()):
        if not mod_name.startswith("exo_drake."):
            continue
        for name, obj in vars(mod).items():
            disp = getattr(obj, "dispatcher", None)
            if callable(getattr(obj, "entry", None)) and disp is not None \
                    and disp.overloads:
                out[f"{mod_name}.{name}"] = disp
    return out


def test_a_loaded_kernel_keeps_no_llvm_module_for_linking():
    # A kernel is called from Python only; the LLVM IR numba parses back
    # from the cache so that other compiled code could inline it (13 MB for
    # a default trial's 11 kernels) is freed once the kernel is ready. The
    # closed loop still runs on the kernels' machine code: 101 ticks in
    # 0.3 s, and the WECC tick's and the ground truth's kernels are among
    # those released.
    r = simulation.run_simulation(load_scenario(None, ["duration=0.3"]))
    assert len(r.log["t"]) == 101 and np.all(np.isfinite(r.log["tau_int_true"]))
    kernels = _loaded_kernels()
    assert {"exo_drake.control.fused.wecc.wecc_update",
            "exo_drake.control.fused.wecc.wecc_feedthrough",
            "exo_drake.station.truth_kernels._truth_kernel"} <= set(kernels)
    kept = [name for name, disp in kernels.items()
            for cres in disp.overloads.values()
            if cres.library._shared_module is not None]
    assert kept == []
