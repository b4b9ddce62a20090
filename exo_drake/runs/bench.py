"""Benchmark support: a recorded stream of walking sensor readings and a
tick timer for the controller Diagrams (``exo-drake bench``,
``benchmarks/*.py``, the exactness tests of the fast paths).

:func:`walking_stream` is recorded once, before any timing, at 333 Hz from
the person's slow-walking reference (1.1 km/h, 40 bpm): joint angles with a
small backpack sway and seeded noise, GRFs cycling left, double and right
stance, gauges g minus a smooth ~10 Nm interaction, and periodic pushes and
fast segments that activate the limits of eqs. 25-27. Deterministic.
"""

from __future__ import annotations

import gc
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from importlib.metadata import PackageNotFoundError, version
from typing import NamedTuple

import numpy as np
from pydrake.systems.analysis import Simulator

from exo_drake.reference.virtual_mass_qp import RebuiltSolver
from exo_drake.control.factory import (ControllerConfig,
                                       make_simplified_controller,
                                       make_wecc_controller)
from exo_drake.dynamics import aot, kernel_cache
from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.config.params import GRAVITY, ExoParams
from exo_drake.ports import LOAD_CELL_PORTS, GaitState
from exo_drake.runs import allocator
from exo_drake.runs.simulation import run_simulation
from exo_drake.station.anthropometry import make_anthropometry
from exo_drake.station.bare_plant import make_bare_plant
from exo_drake.station.gait_design import load_gait_design
from exo_drake.station.gait_reference import GaitReference
from exo_drake.station.person import load_shares
from exo_drake.config.scenario import load_scenario

SENSOR_ORDER = ("joint_position", "joint_velocity", "joint_torque_measured",
                "backpack_pitch", "backpack_rate", "grf_left", "grf_right")


class SensorStream(NamedTuple):
    """``n`` ticks of sensor readings; ``data[name]`` is (n, size)."""

    t: np.ndarray
    data: dict

    @property
    def n(self) -> int:
        return len(self.t)

    def tick(self, k: int) -> dict:
        return {name: arr[k] for name, arr in self.data.items()}


def walking_stream(params: ExoParams, n: int, *, seed: int = 0,
                   body_mass: float = 71.6, height: float = 1.74,
                   speed_kmh: float = 1.1, step_time: float = 1.5
                   ) -> SensorStream:
    """Record ``n`` ticks of walking sensor readings (module docstring)."""
    dt = float(params.control_period)
    t = np.arange(n) * dt
    ref = GaitReference(make_anthropometry(body_mass, height),
                        load_gait_design(), speed=speed_kmh / 3.6,
                        step_time=step_time)
    period = ref.period
    q9 = np.empty((n, 9))
    v9 = np.empty((n, 9))
    for k, tk in enumerate(t):
        q9[k], v9[k], _ = ref.evaluate(float(tk))
    # Person coordinates -> exo joints [LH, LK, RH, RK] (same X2 signs).
    cols = [3, 4, 6, 7]
    qj, vj = q9[:, cols].copy(), v9[:, cols].copy()
    w = 2.0 * math.pi / period
    theta0 = 0.03 * np.sin(w * t)
    theta0_d = 0.03 * w * np.cos(w * t)
    # Fast segments: velocities scaled so the fastest joint reaches ~q̇_max.
    vmax = float(params.limits.velocity_max)
    fast = ((t % 2.0) >= 1.0) & ((t % 2.0) < 1.3)
    peak = np.abs(vj).max(axis=1)
    scale = np.where(fast, np.clip(0.99 * vmax / np.maximum(peak, 1e-3), 1.0,
                                   10.0), 1.0)
    vj *= scale[:, None]
    rng = np.random.default_rng(seed)
    qj += rng.normal(scale=2e-4, size=qj.shape)       # encoder noise
    vj += rng.normal(scale=5e-3, size=vj.shape)
    theta0_d = theta0_d + rng.normal(scale=5e-3, size=n)
    # Loads: designed shares (periodic in the stride) times the weight.
    shares_grid = load_shares(ref)
    phase_t = (t % period) / period * len(ref.t)
    i0 = np.floor(phase_t).astype(int) % len(ref.t)
    i1 = (i0 + 1) % len(ref.t)
    frac = (phase_t - np.floor(phase_t))[:, None]
    shares = (1 - frac) * shares_grid[i0] + frac * shares_grid[i1]
    weight = (body_mass + params.exo_mass) * GRAVITY
    fz = shares * weight + rng.normal(scale=2.0, size=shares.shape)
    fz = np.maximum(fz, 0.0)
    fx = 0.08 * fz * np.sin(2 * w * t)[:, None]
    # Strain gauges: g of the current model minus a smooth interaction.
    wbd = WholeBodyDynamics(params)
    tau_j = np.empty((n, 4))
    for k in range(n):
        q = np.r_[theta0[k], qj[k]]
        a = shares[k, 0] / max(shares[k].sum(), 1e-9)
        g = a * wbd.stance("left", q, np.zeros(5)).g + (1 - a) * wbd.stance(
            "right", q, np.zeros(5)).g
        tau_j[k] = g[1:]
    human = 10.0 * np.sin(w * t[:, None] + np.array([0.0, 1.0, 2.0, 3.0]))
    push = (t % 2.0) < 0.15
    which = (np.floor(t / 2.0).astype(int)) % 4
    amp = 60.0 + 30.0 * ((np.floor(t / 2.0).astype(int) // 4) % 2)
    human[push, which[push]] += amp[push]
    tau_j -= human
    tau_j += rng.normal(scale=0.1, size=tau_j.shape)  # gauge resolution
    data = {
        "joint_position": qj,
        "joint_velocity": vj,
        "joint_torque_measured": tau_j,
        "backpack_pitch": theta0[:, None],
        "backpack_rate": theta0_d[:, None],
        "grf_left": np.column_stack([fx[:, 0], fz[:, 0]]),
        "grf_right": np.column_stack([fx[:, 1], fz[:, 1]]),
    }
    return SensorStream(t, {k: np.ascontiguousarray(v, dtype=float)
                            for k, v in data.items()})


class DiagramTicker:
    """Runs a controller Diagram one periodic discrete update per call, as a
    hardware loop does: :meth:`load` writes the sensor values into fixed
    input ports (the plant side's work), :meth:`step` evaluates the unique
    periodic discrete update at the tick time, stores the new discrete
    state and reads the command (the controller tick)."""

    def __init__(self, diagram, *, period: float):
        self.diagram = diagram
        self.context = diagram.CreateDefaultContext()
        self.period = float(period)
        self._inputs = []
        for name in (*SENSOR_ORDER, *LOAD_CELL_PORTS):
            if not diagram.HasInputPort(name):   # the optional ports
                continue
            port = diagram.GetInputPort(name)
            fixed = port.FixValue(self.context, np.zeros(port.size()))
            self._inputs.append((name, fixed))
        self._cmd = diagram.GetOutputPort("motor_torque")
        self.k = 0

    def load(self, reading: dict) -> None:
        for name, fixed in self._inputs:
            fixed.GetMutableData().get_mutable_value().SetFromVector(
                reading[name])
        self.context.SetTime(self.k * self.period)

    def step(self) -> np.ndarray:
        ctx = self.context
        ctx.SetDiscreteState(self.diagram.EvalUniquePeriodicDiscreteUpdate(
            ctx))
        self.k += 1
        return self._cmd.Eval(ctx)

    def __call__(self, reading: dict) -> np.ndarray:
        self.load(reading)
        return self.step()

    def outputs(self) -> dict:
        d = self.diagram
        return {d.get_output_port(i).get_name():
                d.get_output_port(i).Eval(self.context).copy()
                for i in range(d.num_output_ports())}


def time_ticks(ticker: DiagramTicker, stream: SensorStream, *,
               warmup: int = 50) -> np.ndarray:
    """Wall time [µs] of ``ticker.step()`` for each tick of ``stream`` (the
    sensor values are loaded before the clock starts). The first ``warmup``
    ticks run untimed. Python's cyclic garbage collector is frozen around
    the timed loop (``gc.freeze()``, what a real-time loop does after its
    set-up): otherwise a full collection of the ~10⁶ objects pydrake,
    numba and scipy allocate at import stops a tick for ~4 ms every few
    hundred ticks."""
    for k in range(min(warmup, stream.n)):
        ticker(stream.tick(k))
    out = np.empty(stream.n)
    clock = time.perf_counter_ns
    gc.collect()
    gc.freeze()
    try:
        for k in range(stream.n):
            ticker.load(stream.tick(k))
            t0 = clock()
            ticker.step()
            out[k] = (clock() - t0) * 1e-3
    finally:
        gc.unfreeze()
    return out


def summary(us: np.ndarray) -> dict:
    """median, p99, max [µs]."""
    return {"median": float(np.median(us)),
            "p99": float(np.percentile(us, 99)),
            "max": float(np.max(us))}


def machine_description() -> str:
    """CPU model, cores, Python, Drake (and the compiled-kernel / QP
    package versions) of this machine and the allocator this process runs
    on (runs/allocator.py; the walks' speed depends on it), one line."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    vers = []
    for pkg in ("drake", "numba", "osqp", "numpy"):
        try:
            vers.append(f"{pkg} {version(pkg)}")
        except PackageNotFoundError:
            vers.append(f"{pkg} ?")
    return (f"{cpu}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, {', '.join(vers)}, "
            f"{platform.system()} {platform.release()}, allocator "
            f"{allocator.in_use()}")


def _probe(args: list[str], *, kernels: str | None, timeout: float,
           cache_dir: str | None = None) -> dict:
    """The last JSON line of ``python -m exo_drake.runs.probes ARGS`` in a
    fresh process, with ``$EXO_DRAKE_KERNELS`` = ``kernels`` (None: as this
    process has it) and ``$NUMBA_CACHE_DIR`` = ``cache_dir`` (None: as
    this process has it)."""
    env = dict(os.environ)
    if kernels is not None:
        env[kernel_cache.KERNELS_ENV] = kernels
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    res = subprocess.run([sys.executable, "-m", "exo_drake.runs.probes",
                          *args], capture_output=True, text=True,
                         timeout=timeout, check=False, env=env)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(args[:1])} probe failed:\n"
                           f"{res.stderr[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def peak_rss_of_trial(duration: float, *, out_dir: str | None = None,
                      kernels: str | None = None,
                      timeout: float = 3600.0) -> float:
    """Peak resident memory [MB] of a fresh process that simulates the
    default scenario for ``duration`` s and writes its run folder (log
    included), with the ``kernels`` given (``jit``, ``aot``; None: as this
    process's ``$EXO_DRAKE_KERNELS``) -- :func:`exo_drake.runs.probes.
    rss_main`."""
    with tempfile.TemporaryDirectory() as tmp:
        return float(_probe(["rss", str(float(duration)), str(out_dir or tmp)],
                            kernels=kernels, timeout=timeout)["peak_rss_mb"])


def worker_start(*, cold: bool, kernels: str | None = "jit",
                 timeout: float = 3600.0) -> dict:
    """A fresh process's :func:`exo_drake.runs.probes.worker_start_main`,
    with numba's kernels (``kernels="jit"``) from the machine's kernel
    cache (``cold=False``; warm once any exo-drake command ran) or from an
    empty one (``cold=True``: every kernel compiled, what a worker on a
    machine that never ran these sources pays), or with the ahead-of-time
    module (``kernels="aot"``). Returns ``{"process_s", "build_s",
    "compiled", "kernels"}``: the process's wall time (imports included),
    the builds', how many functions numba compiled, which kernels ran."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        out = _probe(["worker-start"], kernels=kernels, timeout=timeout,
                     cache_dir=tmp if cold else None)
        wall = time.perf_counter() - t0
    return {"process_s": wall, **out}


def bare_plant_realtime_factor(scenario) -> float:
    """Real-time factor of the station's bare MultibodyPlant (no Python
    system, station/bare_plant.py) over ``scenario.duration``: simulated
    time / wall time of ``Simulator.AdvanceTo`` (the build and
    ``Initialize`` outside the clock, as in ``run_simulation``)."""
    bare = make_bare_plant(scenario)
    sim = Simulator(bare.diagram)
    bare.set_initial_state(sim.get_mutable_context())
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(scenario.duration)
    return scenario.duration / (time.perf_counter() - t0)


def stream_statistics(params: ExoParams, stream: SensorStream) -> dict:
    """How the WECC tick sees the stream: ticks per gait state, share of
    ticks whose QP needs the solver (a limit active), share with the
    torque limit or the velocity bound active in the command."""
    d = make_wecc_controller(params)
    tick = d.GetSubsystemByName("wecc_tick")
    ticker = DiagramTicker(d, period=params.control_period)
    states, paths, tau_act, qdd_act = {}, {}, 0, 0
    lim_p, lim_t = params.limits.power_max, params.limits.torque_max
    vmax, dt = params.limits.velocity_max, params.control_period
    for k in range(stream.n):
        r = stream.tick(k)
        tau = np.array(ticker(r))
        out = ticker.outputs()
        st = GaitState(int(out["gait_state"][0])).name
        states[st] = states.get(st, 0) + 1
        path = tick.controller.qp.last_path
        paths[path] = paths.get(path, 0) + 1
        vj = r["joint_velocity"]
        lim = lim_p / np.maximum(np.abs(vj), lim_p / lim_t)
        tau_act += bool(np.any(np.abs(tau) > lim - 1e-6))
        qdd = out["qdd_command"][1:]
        qdd_act += bool(np.any((qdd < (-vmax - vj) / dt + 1e-6)
                               | (qdd > (vmax - vj) / dt - 1e-6)))
    n = float(stream.n)
    return {"ticks": stream.n, "gait_states": states,
            "qp_paths": paths,
            "torque_limit_active": tau_act / n,
            "velocity_bound_active": qdd_act / n}


def realtime_rounds(sim_duration: float, *, rounds: int,
                    log=print) -> list[dict]:
    """Real-time factors of the bare plant, the default WECC closed loop and
    no controller, ``sim_duration`` simulated seconds each, measured one
    after the other in each of ``rounds`` rounds (interleaved: the machine's
    speed drifts between minutes, the ratio within a round compares)."""
    if int(rounds) < 1:
        raise ValueError(f"rounds: must be >= 1, got {rounds!r}")
    base = load_scenario(None, [f"duration={sim_duration}"])
    out = []
    for r in range(int(rounds)):
        rtf = {}
        log(f"round {r + 1}/{rounds}: bare plant (no Python system), "
            f"{sim_duration} s ...")
        rtf["bare_plant"] = bare_plant_realtime_factor(base)
        for ctrl in ("wecc", "none"):
            log(f"round {r + 1}/{rounds}: closed-loop simulation, controller "
                f"{ctrl}, {sim_duration} s ...")
            scenario = load_scenario(None, [f"duration={sim_duration}",
                                            f"controller={ctrl}"])
            rtf[ctrl] = float(run_simulation(scenario).realtime_factor)
        out.append(rtf)
    return out


def median_round(runs: list[dict]) -> int:
    """Index of the round whose WECC / bare-plant ratio is the median (the
    lower one of the middle two for an even count)."""
    ratios = [r["wecc"] / r["bare_plant"] for r in runs]
    return sorted(range(len(runs)), key=ratios.__getitem__)[(len(runs) - 1) // 2]


def run_bench(params: ExoParams, *, ticks: int, sim_duration: float,
              rss_duration: float, rounds: int = 3, cold_start: bool = True,
              aot_kernels: bool = True, log=print) -> tuple[dict, dict]:
    """Everything ``exo-drake bench`` measures, in one run. Returns
    (bench.json dict, extra details for the printed table). The real-time
    factors are those of the round (:func:`realtime_rounds`) whose WECC /
    bare-plant ratio is the median of ``rounds``. A new worker's start
    (:func:`worker_start`) is timed with the kernel cache and, with
    ``cold_start``, with an empty one. With ``aot_kernels`` the kernels are
    compiled ahead of time first (:func:`exo_drake.dynamics.aot.build`;
    its seconds when it was not built yet), and a trial's peak memory and a
    worker's start are measured with them too: ``peak_rss_mb`` is then the
    ahead-of-time trial's, what every trial of these sources runs once the
    module is built."""
    period = params.control_period
    log(f"recording {ticks} ticks of walking ...")
    stream = walking_stream(params, ticks)
    wbd = WholeBodyDynamics(params)
    controllers = {
        "wecc": lambda: make_wecc_controller(params, dynamics=wbd),
        "simplified": lambda: make_simplified_controller(params),
        "rebuilt": lambda: make_wecc_controller(
            params, solver=RebuiltSolver(), dynamics=wbd),
        "wecc_diagram": lambda: make_wecc_controller(
            params, ControllerConfig(form="diagram"), dynamics=wbd),
    }
    ticks_us = {}
    for name, make in controllers.items():
        log(f"timing the {name} tick ...")
        ticks_us[name] = summary(time_ticks(DiagramTicker(make(),
                                                          period=period),
                                            stream))
    base = load_scenario(None, [f"duration={sim_duration}"])
    runs = realtime_rounds(sim_duration, rounds=rounds, log=log)
    rtf = runs[median_round(runs)]
    build = None
    if aot_kernels:
        log("the kernels compiled ahead of time, unless built for these "
            "sources (about 2 min) ...")
        build = aot.build()
    peaks = {"aot": None, "jit": None}
    for kind in (("aot", "jit") if aot_kernels else ("jit",)):
        log(f"peak memory of a {rss_duration} s trial, {kind} kernels "
            "(subprocess) ...")
        peaks[kind] = peak_rss_of_trial(rss_duration, kernels=kind)
    log("a new worker's start with the kernel cache (subprocess) ...")
    start = {"warm": worker_start(cold=False), "cold": None, "aot": None}
    if aot_kernels:
        log("a new worker's start with the ahead-of-time kernels "
            "(subprocess) ...")
        start["aot"] = worker_start(cold=False, kernels="aot")
    if cold_start:
        log("a new worker's start with an empty kernel cache: every kernel "
            "compiled (subprocess, about a minute) ...")
        start["cold"] = worker_start(cold=True)
    result = {
        "wecc_tick_us": ticks_us["wecc"],
        "simplified_tick_us": ticks_us["simplified"],
        "rebuilt_qp_tick_us": ticks_us["rebuilt"],
        "speedup_vs_rebuilt": (ticks_us["rebuilt"]["median"]
                               / ticks_us["wecc"]["median"]),
        "realtime_factor": rtf,
        "wecc_vs_bare_plant": rtf["wecc"] / rtf["bare_plant"],
        "peak_rss_mb": peaks["aot"] if aot_kernels else peaks["jit"],
        "peak_rss_mb_by_kernels": peaks,
        "aot_build_s": (None if build is None or not build["built"]
                        else build["seconds"]),
        "worker_start_s": {k: (None if v is None else v["process_s"])
                           for k, v in start.items()},
        "machine": machine_description(),
    }
    details = {"wecc_diagram_tick_us": ticks_us["wecc_diagram"],
               "stream": stream_statistics(params, stream),
               "sim_duration": sim_duration, "rss_duration": rss_duration,
               "time_step": base.time_step,
               "round_ratios": [r["wecc"] / r["bare_plant"] for r in runs],
               "worker_start": start, "aot_build": build}
    return result, details
