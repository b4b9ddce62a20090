"""What the closed loop costs beyond the bare plant, piece by piece: every
configuration below built once in one process, then interleaved rounds of
``AdvanceTo`` (the machine's drifting speed hits all alike), timed with the
thread's CPU time (steadier than wall time on a shared machine).

    python benchmarks/station_decomposition.py [--rounds 7] [--chunk 2]
        [--set key=value ...]

Configurations (each walks the scenario from the station's initial state):

* ``bare plant``: station/bare_plant.py (the MultibodyPlant and the
  person's C++ reference; no sensor, no drive, no controller);
* ``station``: the station Diagram (its sensors sampled at the tick, as
  the closed loop's), a constant zero motor command, no log;
* ``station, sampler update a no-op`` / ``station, no sampler update``: the
  same with the sensor sampler's periodic update doing nothing / not
  declared (its initialization update kept): what the sampler's Python
  and its own simulator step (half a plant step before each tick) cost;
* ``station, replayed command``: the closed loop's motor command, recorded
  first, replayed by a C++ ``TrajectorySource`` (the plant step at t_k uses
  the command of tick k − 1, the one at t_k + h that of tick k): the closed
  loop's walk, bit for bit, without the controller (checked on its first
  second);
* ``... + station log``: with the station's signals of the run's log (one
  ``Multiplexer`` into one ``VectorLogSink``);
* ``replayed command, no sampler update``: the station's C++ systems
  walking the closed loop's walk, no Python at all;
* ``replayed command, both updates no-ops``: the same with the sampler's
  update and a periodic update at every tick (the controller's instant)
  that do nothing: the floor of any station and controller whose per-tick
  work is a Python update each;
* ``station + controller, no log``;
* ``closed loop, log without the estimate``: the run's log but the
  controller's direct-feedthrough outputs (``tau_int_estimate``, ``fault``);
* ``closed loop``: ``build_simulation``, what ``exo-drake simulate`` runs.

Prints per configuration the median µs per 3 ms tick over the rounds, the
medians over the rounds of its excess over the bare plant and of the ratio
bare / this (both within a round: the machine's drift between rounds
cancels), and each round's time.
"""

import argparse
import statistics
import sys
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (ConstantVectorSource, LogVectorOutput,
                                        Multiplexer, TrajectorySource)
from pydrake.trajectories import PiecewisePolynomial

import exo_drake.station.station as station_module
from exo_drake.config.scenario import load_scenario
from exo_drake.control.factory import make_controller
from exo_drake.ports import COMMAND_PORT, SENSOR_PORTS
from exo_drake.runs.simulation import (CONTROLLER_LOGS, STATION_LOGS,
                                       build_simulation, collect_log,
                                       controller_config, log_drain)
from exo_drake.station.bare_plant import make_bare_plant
from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.station.sensors import SensorSampler

WARM_UP = 0.5   # s simulated before the first round (kernels, first events)


class _NoWork(SensorSampler):
    """The sampler's periodic update, doing nothing."""

    def _periodic(self, context, discrete_state):
        pass

    def _at_tick(self, context, state):
        pass


class _IdleTick(ExoLeafSystem):
    """A periodic discrete update at every control tick that does nothing:
    what any Python controller's update costs before its first line."""

    def __init__(self, period: float):
        super().__init__()
        state = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("idle", state)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._tick)

    def _tick(self, context, discrete_state):
        pass


class _NoUpdate(SensorSampler):
    """The sampler without its periodic update."""

    def DeclarePeriodicDiscreteUpdateEvent(self, *args, **kwargs):
        pass

    def DeclarePeriodicUnrestrictedUpdateEvent(self, *args, **kwargs):
        pass


def _station(sc, builder, sampler=SensorSampler):
    keep = station_module.SensorSampler
    station_module.SensorSampler = sampler
    try:
        return station_module.make_station(sc, builder=builder,
                                           sample_at_tick=True)
    finally:
        station_module.SensorSampler = keep


def _log(b, ports, period):
    mux = b.AddSystem(Multiplexer([p.size() for p in ports]))
    for i, p in enumerate(ports):
        b.Connect(p, mux.get_input_port(i))
    return LogVectorOutput(mux.get_output_port(), b, period)


def build(sc, *, command="zero", log=False, controller=False,
          sampler=SensorSampler, controller_logs=tuple(CONTROLLER_LOGS),
          idle_tick=False):
    """(diagram, set_initial_state(root), sink) of one configuration;
    ``command``: "zero", a PiecewisePolynomial to replay, or ignored with
    ``controller``."""
    b = DiagramBuilder()
    station = _station(sc, b, sampler)
    sd = station.diagram
    logged = [sd.GetOutputPort(p) for p in STATION_LOGS.values()]
    if controller:
        ctrl = b.AddSystem(make_controller(controller_config(sc),
                                           station.params))
        for name in SENSOR_PORTS:
            b.Connect(sd.GetOutputPort(name), ctrl.GetInputPort(name))
        b.Connect(ctrl.GetOutputPort(COMMAND_PORT[0]),
                  sd.GetInputPort(COMMAND_PORT[0]))
        logged += [ctrl.GetOutputPort(CONTROLLER_LOGS[k])
                   for k in controller_logs]
    else:
        src = (ConstantVectorSource(np.zeros(COMMAND_PORT[1]))
               if isinstance(command, str) else TrajectorySource(command))
        b.Connect(b.AddSystem(src).get_output_port(),
                  sd.GetInputPort(COMMAND_PORT[0]))
        if idle_tick:
            b.AddSystem(_IdleTick(station.params.control_period))
    sink = _log(b, logged, station.params.control_period) if log else None
    return (b.Build(), lambda root: station.set_initial_state(root, 0.0),
            sink)


def recorded_command(sc):
    """The closed loop's command over ``sc.duration`` as a zero-order hold
    (module doc) and the run's log."""
    sim = build_simulation(sc)
    s = Simulator(sim.diagram)
    root = s.get_mutable_context()
    sim.station.set_initial_state(root, 0.0)
    s.Initialize()
    s.AdvanceTo(sc.duration)
    log = collect_log(sim, log_drain(sim, root, sc.duration))
    period, h = sim.station.params.control_period, sc.time_step
    rows = log["motor_torque"]
    breaks = np.concatenate([[0.0], np.arange(len(rows)) * period + 0.5 * h])
    return PiecewisePolynomial.ZeroOrderHold(
        breaks, np.vstack([rows, rows[-1:]]).T), log


def configurations(sc) -> dict:
    command, log = recorded_command(sc)
    bare = make_bare_plant(sc)
    out = {"bare plant": (bare.diagram, bare.set_initial_state, None),
           "station (zero command, no log)": build(sc),
           "station, sampler update a no-op": build(sc, sampler=_NoWork),
           "station, no sampler update": build(sc, sampler=_NoUpdate),
           "station, replayed command": build(sc, command=command),
           "station, replayed command + station log": build(
               sc, command=command, log=True),
           "replayed command, no sampler update": build(
               sc, command=command, sampler=_NoUpdate),
           "replayed command, both updates no-ops": build(
               sc, command=command, sampler=_NoWork, idle_tick=True),
           "station + controller, no log": build(sc, controller=True),
           "closed loop, log without the estimate": build(
               sc, controller=True, log=True, controller_logs=[
                   k for k in CONTROLLER_LOGS
                   if k not in ("tau_int_estimate", "fault")])}
    sim = build_simulation(sc)
    out["closed loop"] = (sim.diagram,
                          lambda root: sim.station.set_initial_state(root, 0.0),
                          None)
    # The replay walks the closed loop's walk: the encoders of its first
    # second, bit for bit (the raw sink's rows one tick late: the sensors
    # sample at the tick, and the run's log moves them back).
    d, init, sink = out["station, replayed command + station log"]
    s = Simulator(d)
    init(s.get_mutable_context())
    s.Initialize()
    s.AdvanceTo(1.0)
    q = sink.FindLog(s.get_context()).data().T[:, :4]
    if not np.array_equal(q[1:], log["q"][:len(q) - 1, 1:5]):
        raise RuntimeError("the replayed command does not reproduce the walk")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--chunk", type=float, default=2.0,
                    help="simulated seconds per round (default 2)")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    a = ap.parse_args(argv)
    if a.rounds < 1 or not a.chunk > 0:
        ap.error("--rounds must be >= 1 and --chunk > 0")
    total = WARM_UP + a.rounds * a.chunk
    sc = load_scenario(None, [f"duration={total}", *a.overrides])
    sims = {}
    for name, (diagram, init, _) in configurations(sc).items():
        s = Simulator(diagram)
        init(s.get_mutable_context())
        s.Initialize()
        s.AdvanceTo(WARM_UP)
        sims[name] = s
    period = 0.003
    times = {name: [] for name in sims}
    t = WARM_UP
    for _ in range(a.rounds):
        t += a.chunk
        for name, s in sims.items():
            c0 = time.thread_time()
            s.AdvanceTo(t)
            times[name].append((time.thread_time() - c0) / (a.chunk / period)
                               * 1e6)
    bare = times["bare plant"]
    print(f"{a.rounds} rounds of {a.chunk:g} s, thread CPU time, us per 3 ms "
          f"tick (overrides: {' '.join(a.overrides) or 'none'}); '- bare' "
          "and 'ratio': medians over the rounds of the round's difference to "
          "and ratio with the bare plant")
    print(f"{'configuration':42s} {'median':>6s} {'- bare':>6s} "
          f"{'ratio':>6s}  rounds")
    for name, v in times.items():
        excess = statistics.median(y - x for x, y in zip(bare, v))
        ratio = statistics.median(x / y for x, y in zip(bare, v))
        print(f"{name:42s} {statistics.median(v):6.0f} {excess:6.0f} "
              f"{ratio:6.3f}  " + " ".join(f"{x:.0f}" for x in v))
    return 0


if __name__ == "__main__":
    sys.exit(main())
