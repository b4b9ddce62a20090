"""Plausibility of the controllers' sensor inputs (not in the paper; the
ranges are ``params.plausibility``).

A reading outside its range is replaced by NaN before the blocks see it,
so the controller takes its non-finite path: joint angle, speed, backpack
pitch or rate, strain gauge -> ``Fault.SENSOR_INVALID`` (gauges not on a leg
at its joint stop); a foot's GRF -> ``Fault.GRF_INVALID``. Stateless (the
LCM decoder holds its last plausible value instead). One implementation,
:func:`check_core` on the 18-vector of ``SENSOR_PORTS``. The ranges and
their reasons: docs/architecture.md, "Plausibility and robot-side limits".
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import (BasicVector, Context, ValueProducer)

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.dynamics.jit import (C1, I8, R1, Tuple, config_array, core,
                                    kernel, record)
from exo_drake.control.blocks.estimate_conditioning import (at_stop_core,
                                                            joint_stop_bounds)
from exo_drake.config.params import ExoParams
from exo_drake.ports import LOAD_CELL_PORTS, SENSOR_PORTS

__all__ = ["PLAUSIBILITY_T", "PlausibilityConfig", "SensorPlausibility",
           "check_core", "check_sensors"]

SIZE = sum(SENSOR_PORTS.values())   # 18
_OFFSETS = {}
_k = 0
for _name, _n in SENSOR_PORTS.items():
    _OFFSETS[_name] = _k
    _k += _n
# Fixed layout of the 18-vector (exo_drake.ports): asserted, used as numbers.
assert [_OFFSETS[n] for n in SENSOR_PORTS] == [0, 4, 8, 12, 13, 14, 16]


class PlausibilityConfig(NamedTuple):
    """The ranges of ``params.plausibility`` (:meth:`from_params`)."""

    enabled: bool
    q_lo: np.ndarray      # 4 [rad]: joint ranges − angle margin
    q_hi: np.ndarray      # 4
    v_max: float          # rad/s (>= is implausible)
    tau_max: float        # Nm
    pitch_max: float      # rad
    rate_max: float       # rad/s
    fz_min: float         # N
    fz_max: float         # N
    mu: float             # |Fx| <= mu max(Fz, 0) + margin
    margin: float         # N
    stop_lo: np.ndarray   # 5: the joint-stop gate's bounds (q = [θ0, joints])
    stop_hi: np.ndarray   # 5

    @classmethod
    def from_params(cls, params: ExoParams) -> "PlausibilityConfig":
        pl, lim = params.plausibility, params.limits
        m = pl.angle_margin_deg
        lo = [lim.hip_min_deg - m, lim.knee_min_deg - m] * 2
        hi = [lim.hip_max_deg + m, lim.knee_max_deg + m] * 2
        stop_lo, stop_hi = joint_stop_bounds(params)
        return cls(bool(pl.enabled), config_array(np.radians(lo)),
                   config_array(np.radians(hi)),
                   float(pl.joint_speed_shutdown), float(pl.joint_torque_max),
                   float(pl.pitch_max), float(pl.pitch_rate_max),
                   float(pl.grf_vertical_min), float(pl.grf_vertical_max),
                   float(pl.grf_friction_max), float(pl.grf_margin),
                   stop_lo, stop_hi)


PLAUSIBILITY_T = record(PlausibilityConfig, q_lo=1, q_hi=1, stop_lo=1,
                        stop_hi=1)


@core
def check_core(cfg, u):
    """(the 18 sensor entries with every implausible one NaN, fault bits:
    SENSOR_INVALID (2) | GRF_INVALID (1)); module docstring. NaN / inf
    entries pass unchanged (the blocks flag them)."""
    out = u.copy()
    bits = 0
    if not cfg.enabled:
        return out, bits
    for i in range(4):
        q = u[i]
        if q < cfg.q_lo[i] or q > cfg.q_hi[i]:
            out[i] = math.nan
            bits |= 2
        if abs(u[4 + i]) >= cfg.v_max:
            out[4 + i] = math.nan
            bits |= 2
    qs = np.empty(5)
    qs[0] = 0.0
    for i in range(4):
        qs[1 + i] = out[i]
    stop = at_stop_core(cfg.stop_lo, cfg.stop_hi, qs)
    for i in range(4):
        if abs(u[8 + i]) > cfg.tau_max and not stop[1 + i]:
            out[8 + i] = math.nan
            bits |= 2
    if abs(u[12]) > cfg.pitch_max:
        out[12] = math.nan
        bits |= 2
    if abs(u[13]) > cfg.rate_max:
        out[13] = math.nan
        bits |= 2
    for f in (14, 16):
        fx, fz = u[f], u[f + 1]
        if (fz < cfg.fz_min or fz > cfg.fz_max
                or abs(fx) > cfg.mu * max(fz, 0.0) + cfg.margin):
            out[f] = math.nan
            out[f + 1] = math.nan
            bits |= 1
    return out, bits


@core
def check_load_cells_core(cfg, u, k):
    """(``u`` with each implausible load cell pair NaN, ``Fault.GRF_INVALID``
    if any): the two load cells at u[k:k + 4] ([F_x, F_z] of the person's
    foot on each footplate) within the force plates' range, |F_x|, |F_z| <=
    ``fz_max`` (no friction cone: the strap passes shear without a normal
    load, e.g. pulling a lifted foot forward). NaN (a robot without load
    cells) passes unchanged and is no fault."""
    out = u.copy()
    bits = 0
    if not cfg.enabled:
        return out, bits
    for f in (k, k + 2):
        fx, fz = u[f], u[f + 1]
        if not (math.isfinite(fx) and math.isfinite(fz)):
            continue
        if abs(fz) > cfg.fz_max or abs(fx) > cfg.fz_max:
            out[f] = math.nan
            out[f + 1] = math.nan
            bits |= 1
    return out, bits


check_sensors = kernel(Tuple((C1, I8))(PLAUSIBILITY_T, R1))(check_core)


@kernel(Tuple((C1, I8))(PLAUSIBILITY_T, R1))
def check_sensors_and_cells(cfg, u):
    """:func:`check_core` on u[:18], then :func:`check_load_cells_core` on
    u[18:22]: their entries and bits."""
    out, bits = check_core(cfg, u)
    out, cells = check_load_cells_core(cfg, out, SIZE)
    return out, bits | cells


class SensorPlausibility(ExoLeafSystem):
    """The sensor ports in, the same ports out with every implausible entry
    NaN (module docstring), and ``fault`` (1, the bits as a float). Direct
    feedthrough, no state.

    .. pydrake_system::

        name: SensorPlausibility
        input_ports:
        - joint_position
        - joint_velocity
        - joint_torque_measured
        - backpack_pitch
        - backpack_rate
        - grf_left
        - grf_right
        output_ports:
        - joint_position
        - joint_velocity
        - joint_torque_measured
        - backpack_pitch
        - backpack_rate
        - grf_left
        - grf_right
        - fault

    Args:
        params: ``params.plausibility``, ``params.limits``,
            ``params.conditioning.joint_stop_margin_deg``.
        load_cells: the ``LOAD_CELL_PORTS`` in and out too
            (:func:`check_load_cells_core`).
    """

    def __init__(self, params: ExoParams, *, load_cells: bool = False) -> None:
        super().__init__()
        self._cfg = PlausibilityConfig.from_params(params)
        ports = dict(SENSOR_PORTS, **(LOAD_CELL_PORTS if load_cells else {}))
        self._check = (check_sensors_and_cells if load_cells
                       else check_sensors).entry()
        self._in = [self.DeclareVectorInputPort(n, k)
                    for n, k in ports.items()]
        self._cache = self.DeclareCacheEntry(
            "checked sensors",
            ValueProducer(allocate=lambda: Value[object](None),
                          calc=self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket()})
        offsets = dict(_OFFSETS, **{n: SIZE + 2 * i
                                    for i, n in enumerate(LOAD_CELL_PORTS)})
        for name, k in ports.items():
            self.DeclareVectorOutputPort(
                name, BasicVector(k), self._port_calc(offsets[name], k),
                prerequisites_of_calc={self._cache.ticket()})
        self.DeclareVectorOutputPort(
            "fault", 1, lambda c, o: o.SetAtIndex(
                0, float(self._cache.Eval(c)[1])),
            prerequisites_of_calc={self._cache.ticket()})

    def _port_calc(self, lo: int, k: int):
        def calc(context: Context, output) -> None:
            output.SetFromVector(self._cache.Eval(context)[0][lo:lo + k])
        return calc

    @property
    def config(self) -> PlausibilityConfig:
        return self._cfg

    def _calc(self, context: Context, value) -> None:
        u = np.concatenate([p.Eval(context) for p in self._in])
        out, bits = self._check(self._cfg, u)
        value.set_value((out, int(bits)))
