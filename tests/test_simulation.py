"""The simulation runner: run folder, schemas, interrupt safety, CLI."""

import dataclasses as dc
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from scipy.optimize import linprog
from pydrake.systems.analysis import Simulator

from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.dynamics.kernels import planar_flight
from exo_drake.logs.log_schema import validate_log
from exo_drake.ports import GaitState
from exo_drake.config.params import load_params
from exo_drake.config.scenario import load_scenario
import exo_drake.runs.simulation as simulation
import exo_drake.runs.saturation as saturation
from exo_drake.runs.viewer import start_meshcat
from exo_drake.cli.main import main

METRIC_KEYS = {"subject", "controller", "mode", "duration_s", "realtime_factor",
               "interaction_torque_nm_per_kg", "estimator_error_nm_per_kg",
               "max_abs_motor_torque_nm", "faults", "saturated_ticks",
               "saturated_ticks_needed", "saturated_ticks_double_stance"}


def test_run_folder_has_scenario_log_and_metrics(tmp_path):
    s = load_scenario(None, ["duration=1.2", "controller=none"])
    r = simulation.run_simulation(s, out_dir=tmp_path)
    assert {p.name for p in tmp_path.iterdir()} >= {"scenario.yaml", "log.npz",
                                                   "metrics.json"}
    # The resolved scenario loads back to the same scenario.
    assert load_scenario(tmp_path / "scenario.yaml") == s
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert METRIC_KEYS <= set(m) and m["interrupted"] is False
    for joint in ("hip", "knee"):
        for phase in ("stance", "swing", "whole"):
            assert set(m["interaction_torque_nm_per_kg"][joint][phase]) == {
                "true", "estimated"}
    log = dict(np.load(tmp_path / "log.npz"))
    validate_log(log)
    # 333 Hz logging: 1.2 s -> 401 samples (t = 0 .. 1.2 every 3 ms).
    assert len(log["t"]) == pytest.approx(1.2 / 0.003 + 1, abs=1)
    np.testing.assert_allclose(np.diff(log["t"]), 0.003, atol=1e-9)
    # Controller none commands nothing.
    assert m["max_abs_motor_torque_nm"] == 0.0 and m["saturated_ticks"] == 0
    assert r.metrics == m


class _InterruptingSimulator(simulation.Simulator):
    def AdvanceTo(self, t):
        if t > 0.6:
            raise KeyboardInterrupt
        return super().AdvanceTo(t)


def test_interrupted_run_keeps_its_log(tmp_path, monkeypatch):
    monkeypatch.setattr(simulation, "Simulator", _InterruptingSimulator)
    s = load_scenario(None, ["duration=5", "controller=none"])
    r = simulation.run_simulation(s, out_dir=tmp_path)
    assert r.interrupted
    log = dict(np.load(tmp_path / "log.npz"))
    # Chunks of 0.25 s: the interrupt hits the chunk ending at 0.75 s, so
    # what was logged up to 0.5 s is on disk (167 samples).
    assert log["t"][-1] == pytest.approx(0.5, abs=0.004)
    assert json.loads((tmp_path / "metrics.json").read_text())["interrupted"]


@pytest.mark.slow  # a subprocess simulation
def test_sigterm_still_writes_the_log(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "exo_drake.cli.main", "simulate",
                             "--controller", "none", "--duration", "60",
                             "--out", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    # Wait for the first checkpoint (10 s simulated): the loop is running.
    # (A fixed sleep after the scenario file raced the build, which takes
    # 40 s when the numba kernels compile in a fresh cache.)
    deadline = time.time() + 300
    while not (out / "log.npz").exists() and time.time() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    text = proc.communicate(timeout=60)[0].decode()
    assert proc.returncode == 130, text
    assert "interrupted" in text
    log = dict(np.load(out / "log.npz"))
    assert 0.0 < log["t"][-1] < 60.0
    assert json.loads((out / "metrics.json").read_text())["interrupted"] is True


def test_simulate_cli_prints_table(tmp_path, capsys):
    assert main(["simulate", "--duration", "1", "--controller", "none",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "mean |tau_int| [Nm/kg]" in out and "real time" in out


def test_simulate_cli_bad_override_names_the_field(capsys):
    with pytest.raises(SystemExit) as e:
        main(["simulate", "--set", "speed_kmh=9"])
    assert "speed_kmh" in str(e.value) and "km/h" in str(e.value)


@pytest.mark.parametrize("overrides, want", [
    ([], ["MeshcatVisualizer"]),      # illustration only, as before
    (["visualization.publish_proximity=true",
      "visualization.publish_contacts=true"],
     ["MeshcatVisualizer", "MeshcatVisualizer", "ContactVisualizer"]),
    (["visualization.publish_illustration=false"], []),
])
def test_meshcat_shows_what_the_scenarios_visualization_asks(overrides, want):
    s = load_scenario(None, ["duration=0.1", *overrides])
    sim = simulation.build_simulation(s, meshcat=Meshcat())
    kinds = [type(v).__name__.split("_")[0] for v in sim.diagram.GetSystems()
             if "Visualizer" in type(v).__name__]
    assert kinds == want


def _listening_addresses(port: int) -> set[str]:
    """The IPv4/IPv6 addresses a TCP socket listens on at ``port``
    (/proc/net/tcp*, state 0A = LISTEN), as hex."""
    out = set()
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(name) as f:
            for line in f.readlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                addr, p = local.rsplit(":", 1)
                if state == "0A" and int(p, 16) == port:
                    out.add(addr)
    return out


def test_meshcat_binds_the_loopback_address_only_unless_asked():
    # Drake's default host "*" serves the scene to the whole network; the
    # project's Meshcat (runs/viewer.py) binds the loopback address, read
    # back from the kernel's socket table: 127.0.0.1 is 0100007F in
    # /proc/net/tcp (little-endian hex), ::1 in tcp6
    m = start_meshcat()
    addrs = _listening_addresses(m.port())
    assert addrs and addrs <= {"0100007F",
                               "00000000000000000000000001000000"}, addrs
    everywhere = start_meshcat(host="*")
    assert _listening_addresses(everywhere.port()) & {
        "00000000", "00000000000000000000000000000000"}


def test_record_writes_a_self_contained_meshcat_replay(tmp_path):
    s = load_scenario(None, ["duration=0.3", "controller=none"])
    html = tmp_path / "replay.html"
    simulation.run_simulation(s, record_html=html)
    text = html.read_text()
    # Meshcat's StaticHtml inlines its viewer and the recorded animation.
    assert text.lstrip().lower().startswith("<!doctype html") or "<html" in text[:500]
    assert "meshcat" in text.lower() and len(text) > 100_000


def test_fused_wecc_runs_the_same_closed_loop_as_the_reference_diagram():
    """``run_simulation`` builds WECC as the fused one-system tick; the
    multi-system Diagram (``form="diagram"``) is the reference. Closed loop,
    2 s of walking (heel strike, double and single stance): the two runs are
    identical -- measured bit for bit; 1e-9 allows for a different
    floating-point summation order in a future kernel."""
    s = load_scenario(None, ["duration=2.0"])
    a = simulation.run_simulation(s)
    b = simulation.run_simulation(
        s, controller=dc.replace(simulation.controller_config(s),
                                 form="diagram"))
    assert a.scenario == b.scenario
    for key in ("motor_torque", "tau_int_estimate", "q", "tau_int_true",
                "gait_state", "fault"):
        np.testing.assert_allclose(a.log[key], b.log[key], atol=1e-9,
                                   rtol=0, err_msg=key)
    assert np.max(np.abs(a.log["motor_torque"])) > 5.0  # the drives work


def test_human_q_logs_the_persons_joint_angles():
    """``human_q`` = the person's [LH, LK, LA, RH, RK, RA] angles. At t = 0
    the exo's links are set equal to the person's (Station
    .set_initial_state), so the hip/knee columns equal the exo's link
    angles: the encoders' q (on the rotors) less the springs' wind-up
    τ_gauge / k (the holding torque, up to 37 Nm / 3e4 Nm/rad = 1.2 mrad;
    the gauge's 0.3 Nm quantum is 1e-5 rad)."""
    s = load_scenario(None, ["duration=0.3", "controller=none"])
    log = simulation.run_simulation(s).log
    validate_log(log)
    assert log["human_q"].shape == (len(log["t"]), 6)
    k = load_params().drive.transmission_stiffness
    link = log["q"][0, 1:] - log["joint_torque_measured"][0] / k
    np.testing.assert_allclose(log["human_q"][0, [0, 1, 3, 4]], link,
                               atol=1.2e-5)
    assert np.abs(log["q"][0, 1:] - link).max() > 5e-4  # wound springs
    # A walking knee is flexed (negative, DESIGN signs) somewhere.
    assert np.min(log["human_q"][:, [1, 4]]) < np.radians(-5)


def test_saturation_counts_separate_needed_from_controller_made_limits():
    """Tick 0: +80 Nm at the left hip while the person still pushes +10 Nm
    the same way (true τ_int 10, τ_int* 0) -> the transparent command is
    90 Nm, beyond the limit: needed. Tick 1: +80 Nm while the person pulls
    -30 Nm -> 50 Nm would have been transparent: the controller made that
    limit. Tick 2: 20 Nm, not at the limit. Tick 3: -80 Nm at the right
    knee with τ_int* = +5 and true τ_int -10 -> -95 Nm: needed. So 3 ticks
    at the limit, 2 of them needed."""
    n = 4
    log = {"t": np.arange(n) * 0.003,
           "motor_torque": np.zeros((n, 4)),
           "tau_int_true": np.zeros((n, 5)),
           "tau_int_desired": np.zeros((n, 5))}
    log["motor_torque"][:, 0] = [80.0, 80.0, 20.0, 0.0]
    log["tau_int_true"][:, 1] = [10.0, -30.0, 50.0, 0.0]
    log["motor_torque"][3, 3] = -80.0
    log["tau_int_true"][3, 4] = -10.0
    log["tau_int_desired"][3, 4] = 5.0
    assert saturation.saturation_counts(log, 80.0) == (3, 2, 0)


def test_double_stance_needed_is_the_best_command_of_the_closed_chain():
    """In double stance the transparent command is a one-parameter family
    (the closed chain's co-contraction direction). At a walking posture:
    tick 0 commands 80 Nm along that direction alone with no interaction
    -- the best member is zero torque, the limit was the controller's own
    squeeze (the open-chain rule, blind to the family, would call it
    needed: 80 Nm of command with nothing to remove is its own
    "transparent command"); tick 1 carries a 300 Nm person torque about
    the left hip on top: the best member, found by a dense search over the
    family, is above 80 Nm -- needed. Every member keeps the motion: Sᵀ Δτ
    + Jᵀ δ = τ_fly − τ* in all seven flight rows."""
    q = np.radians([2.0, 20.0, -5.0, -10.0, -15.0])
    model = WholeBodyDynamics(load_params()).planar
    _, _, _, JL, JR, _, _ = planar_flight(model, q, np.zeros(5))
    J = np.vstack([JL[[0, 2]], JR[[0, 2]]])
    nul = np.linalg.svd(J[:, :3].T)[2][-1]
    c = -J[:, 3:].T @ nul                      # the co-contraction pattern
    squeeze = 80.0 * c / np.max(np.abs(c))
    n = 2
    log = {"t": np.arange(n) * 0.003, "q": np.tile(q, (n, 1)),
           "motor_torque": np.tile(squeeze, (n, 1)),
           "tau_int_true": np.zeros((n, 5)), "tau_int_desired": np.zeros((n, 5)),
           "tau_int_fly_true": np.zeros((n, 7)),
           "gait_state": np.full(n, float(GaitState.DOUBLE_STANCE))}
    log["tau_int_fly_true"][1, 3] = 300.0
    best0 = saturation.closed_chain_command(model, q, squeeze, np.zeros(7),
                                            np.zeros(5))
    np.testing.assert_allclose(best0, 0.0, atol=1e-6)
    fly1 = log["tau_int_fly_true"][1]
    best1 = saturation.closed_chain_command(model, q, squeeze, fly1,
                                            np.zeros(5))
    # The dense search over the family: τ'(s) = τ_m + Δτ(δ0 + s n).
    d0 = np.linalg.lstsq(J[:, :3].T, fly1[:3], rcond=None)[0]
    a = squeeze + fly1[3:] - J[:, 3:].T @ d0
    grid = np.linspace(-2000.0, 2000.0, 400001)
    worst = np.max(np.abs(a[None] + grid[:, None] * c[None]), axis=1)
    assert np.max(np.abs(best1)) == pytest.approx(worst.min(), abs=0.05)
    assert worst.min() > 80.0
    # The family keeps the motion: the flight rows balance for any member.
    delta = np.linalg.lstsq(J[:, 3:].T, (fly1[3:] - (best1 - squeeze)),
                            rcond=None)[0]
    np.testing.assert_allclose(J.T @ delta - fly1 + np.r_[0, 0, 0,
                                                          best1 - squeeze],
                               0.0, atol=1e-6)
    assert saturation.saturation_counts(log, 80.0, load_params()) == (2, 1, 2)


def test_a_stop_wrapped_by_a_compiled_kernel_is_an_interrupt():
    """The cluster stops a running trial with an asynchronous
    KeyboardInterrupt; landing inside a Python callback of a numba kernel
    it comes back as SystemError caused by it, and must stop the run (log
    written, trial "interrupted"), not fail it."""
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as k:
            raise SystemError("wecc_update returned a result with an "
                              "exception set") from k
    except SystemError as e:
        wrapped = e
    assert simulation.is_interrupt(wrapped)
    assert simulation.is_interrupt(KeyboardInterrupt())
    assert not simulation.is_interrupt(SystemError("a real failure"))
    try:
        try:
            raise ValueError("bad")
        except ValueError:
            raise RuntimeError("while handling")   # implicit context
    except RuntimeError as e:
        assert not simulation.is_interrupt(e)


def test_one_log_sink_holds_every_signal_as_its_port_gives_it():
    # The run logs every signal through one Multiplexer into one sink at the
    # control period; its column blocks (log_slices) are the ports' sizes,
    # the fused controller's feedthrough (estimate, fault) last, from its
    # held copy, one tick late: the drain moves it back, so each drained
    # block equals what its port gives at that tick.
    s = load_scenario(None, ["duration=0.15"])
    sim = simulation.build_simulation(s)
    ports = {**{k: sim.station.diagram.GetOutputPort(p)
                for k, p in simulation.STATION_LOGS.items()},
             **{k: sim.controller.GetOutputPort(p)
                for k, p in simulation.CONTROLLER_LOGS.items()
                if k not in simulation.HELD_LOGS}}
    for k in simulation.HELD_LOGS:
        ports[k] = sim.controller.GetOutputPort(simulation.CONTROLLER_LOGS[k])
    assert list(sim.log_slices) == list(ports)
    assert [sl.stop - sl.start for sl in sim.log_slices.values()] == [
        p.size() for p in ports.values()]
    assert sim.sink.get_input_port().size() == sum(
        p.size() for p in ports.values())
    assert sim.late == slice(sim.log_slices["tau_int_estimate"].start,
                             sim.log_slices["fault"].stop)
    # The sensors sample at the tick (h = 1.5 ms): their columns are one
    # tick late too, the rest of the station's are on time.
    assert sim.station.sensors_at_tick
    assert sim.sampled_late == (
        "joint_position", "joint_velocity", "backpack_pitch", "backpack_rate",
        "grf_left", "grf_right", "tau_int_true", "joint_torque_measured",
        "tau_int_joint_true", "tau_int_fly_true")
    simulator = Simulator(sim.diagram)
    root = simulator.get_mutable_context()
    sim.station.set_initial_state(root, 0.0)
    simulator.Initialize()
    drain = simulation.log_drain(sim, root, 0.3)
    for t_end in (0.15, 0.1505):   # at a tick, then between two
        simulator.AdvanceTo(t_end)
        drain.drain()
        rows, t = drain.rows()
        assert len(t) == 51                 # t = 0, 3 ms, ..., 150 ms
        np.testing.assert_allclose(np.diff(t), 0.003, atol=1e-12)
        if t_end == 0.15:
            # The last row is the ports' values now (published at 150 ms)
            # with the tick's own sample, which its update has not taken
            # yet: on a clone holding it (the sensors and the feedthrough
            # of them; the other ports read the same there).
            sampled = root.Clone()
            sim.station.take_sample(sampled)
            for key, port in ports.items():
                np.testing.assert_array_equal(
                    rows[-1, sim.log_slices[key]],
                    port.Eval(port.get_system().GetMyContextFromRoot(sampled)),
                    err_msg=key)
            stale = sim.station.diagram.GetOutputPort("joint_position").Eval(
                sim.station.diagram.GetMyContextFromRoot(root))
            assert not np.array_equal(
                rows[-1, sim.log_slices["joint_position"]], stale)
            at_tick = rows[-1].copy()
    # Past the tick (its update done), the same row from the held copy.
    np.testing.assert_array_equal(rows[-1], at_tick)


def test_the_log_from_the_held_feedthrough_is_the_live_ports(monkeypatch):
    # The same walk logged from the fused controller's held feedthrough
    # (one tick late, moved back by the drain) and from its live ports:
    # every array equal, in chunks of 0.1 s ending between ticks, the walk
    # ending between ticks (0.5 s) and on one (0.3 s: the last row's
    # feedthrough evaluated there). The live ports read the sensors at the
    # log's instant: half a step before the tick (a sampler at the tick
    # needs the held copy: build_simulation says so).
    make = simulation.make_station
    for duration in (0.5, 0.3):
        s = load_scenario(None, [f"duration={duration}"])
        held = simulation.run_simulation(s, chunk_s=0.1)
        with monkeypatch.context() as m:
            m.setattr(simulation, "HELD_FEEDTHROUGH_PORT", ("no_port", 6))
            with pytest.raises(ValueError, match="held feedthrough"):
                simulation.build_simulation(s)
            m.setattr(simulation, "make_station", lambda *a, **k: make(
                *a, **{**k, "sample_at_tick": False}))
            live = simulation.run_simulation(s, chunk_s=0.1)
        assert sorted(held.log) == sorted(live.log)
        for key in held.log:
            np.testing.assert_array_equal(held.log[key], live.log[key],
                                          err_msg=key)
        assert np.max(np.abs(held.log["tau_int_estimate"])) > 1.0


def test_sensors_at_the_tick_log_the_half_step_samplers_walk(monkeypatch):
    # The sampler at the tick (an unrestricted update beside the plant's
    # step, reading the context before it) and the sampler half a step
    # before the tick read the same state, contact results and noise index
    # (sensors.py): the same walk, every logged array equal bit for bit,
    # the sensor columns moved back from one tick late; with noise on every
    # channel, in chunks of 0.1 s ending between ticks and a checkpoint on
    # one (0.3 s), the walk ending on a tick (its last row from a clone
    # holding the tick's sample).
    s = load_scenario(None, [
        "duration=0.45", "sensors.torque_noise_std=0.5",
        "sensors.imu_pitch_noise_std=0.002", "sensors.imu_rate_noise_std=0.01",
        "sensors.grf_noise_std=5"])
    make = simulation.make_station
    logs = {}
    for at_tick in (True, False):
        with monkeypatch.context() as m:
            m.setattr(simulation, "make_station",
                      lambda *a, _at=at_tick, **k: make(
                          *a, **{**k, "sample_at_tick": _at}))
            logs[at_tick] = simulation.run_simulation(s, chunk_s=0.1).log
    assert sorted(logs[True]) == sorted(logs[False])
    for key in logs[True]:
        np.testing.assert_array_equal(logs[True][key], logs[False][key],
                                      err_msg=key)
    assert len(logs[True]["t"]) == 151
    assert np.ptp(logs[True]["grf_left"][:, 1]) > 100.0   # steps taken


def test_the_closed_chains_best_command_is_the_exact_minimax():
    # min_s max_j |a_j + s c_j| on random problems: never above a linear
    # program's optimum (scipy's HiGHS, which it replaced) by more than
    # rounding, the smallest |s| among minimisers, 0 when c = 0; a case by
    # hand: a = (3, -1), c = (1, 1) -> s = -1, both at |2|.
    rng = np.random.default_rng(7)
    for _ in range(300):
        a = rng.normal(0.0, 50.0, 4)
        c = rng.normal(0.0, 1.0, 4) * (rng.random(4) > 0.2)
        lp = linprog([0.0, 1.0], A_ub=np.r_[np.c_[c, -np.ones(4)],
                                            np.c_[-c, -np.ones(4)]],
                     b_ub=np.r_[-a, a], bounds=[(None, None), (0, None)],
                     method="highs")
        exact = np.max(np.abs(a + saturation.minimax_step(a, c) * c))
        assert exact <= lp.fun + 1e-9 * max(1.0, lp.fun)
    assert saturation.minimax_step(np.array([3.0, -1.0]),
                                   np.array([1.0, 1.0])) == -1.0
    assert saturation.minimax_step(np.array([3.0, -1.0]), np.zeros(2)) == 0.0

