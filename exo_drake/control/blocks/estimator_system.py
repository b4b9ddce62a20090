"""The interaction-torque estimator's LeafSystem (Section III-A, eqs.
15-19): :class:`InteractionTorqueEstimator`, the block of the multi-system
WECC Diagram. What it computes -- one implementation, which the fused WECC
tick calls too -- is :mod:`exo_drake.control.blocks.estimator`."""

from __future__ import annotations

import warnings

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import (BasicVector, Context, DiscreteValues,
                                       ValueProducer)

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.config.params import ExoParams
from exo_drake.control.blocks.estimator import (NO_QDD, NO_LOAD_CELLS, NQ,
                                                EstimatorConfig,
                                                EstimatorResult,
                                                estimate_dynamics,
                                                estimate_split_dynamics,
                                                estimate_split_tick,
                                                estimate_tick)


class InteractionTorqueEstimator(ExoLeafSystem):
    """τ_int ∈ R⁵ from the joint torques (eqs. 15-19), see module docstring.

    .. pydrake_system::

        name: InteractionTorqueEstimator
        input_ports:
        - dynamics
        - joint_torque_measured
        - gamma
        - qdd (optional)
        - grf (split only)
        - load_cells (load cells only)
        output_ports:
        - tau_int_estimate
        - fault
        - tau_int_stances (split only)
        - load_cells_used (split only)

    Input ports:
        dynamics (abstract): :class:`TickDynamics` from StanceDynamics.
        joint_torque_measured (4): strain-gauge τ_joint [Nm].
        gamma (1): eq. 18 (left foot F_x/F_y).
        qdd (5): q̈ [rad/s²] for the inertial term; only with
        ``use_acceleration=True``.
    Output ports:
        tau_int_estimate (5): [backpack, LH, LK, RH, RK] [Nm].
        fault (1): Fault bits of this estimate, as a float.

    With ``split`` (the closed-chain QP takes it) the estimate comes from
    :func:`estimate_split_core`: input ports grf (4: [F_lx, F_lz, F_rx,
    F_rz] the plates) and load_cells (4, ``LOAD_CELL_PORTS``; NaN: none)
    with ``load_cells``, output ports tau_int_stances (10: τ_int in the
    left, then the right stance model) and load_cells_used (4: the readings
    eqs. 16-17 used, zeros when none).

    Args:
        params: ``params.control_period`` (the hold update period).
        use_acceleration: add M_i q̈ (the paper neglects it, Section III-A).
        method: "bounded" (default, continuous) or "eq19" (literal).
        friction_coefficient: μ of the right-foot cone, method "bounded".
        load_cells: the exo's own ankle forces from load cells in eqs.
            16-17 (:func:`estimate_split_core`; implies ``split``).
        inertia_gain: β of β M_i q̈ (``use_acceleration``).
        split: the two stance models' estimates out (above).
    """

    def __init__(self, params: ExoParams, *, use_acceleration: bool = False,
                 method: str = "bounded",
                 friction_coefficient: float = 1.0,
                 load_cells: bool = False, inertia_gain: float = 1.0,
                 split: bool = False) -> None:
        super().__init__()
        self._cfg = EstimatorConfig.make(
            method=method, use_acceleration=use_acceleration,
            friction_coefficient=friction_coefficient, load_cells=load_cells,
            inertia_gain=inertia_gain)
        self._method = method
        self._split = bool(split or load_cells)
        self._step = estimate_tick.entry()
        self._split_step = estimate_split_tick.entry() if self._split else None
        self._said_no_cells = False
        self._period = float(params.control_period)
        self._dyn = self.DeclareAbstractInputPort(
            "dynamics", Value[object](None))
        self._tau_j = self.DeclareVectorInputPort("joint_torque_measured", 4)
        self._gamma = self.DeclareVectorInputPort("gamma", 1)
        self._qdd = (self.DeclareVectorInputPort("qdd", NQ)
                     if self._cfg.use_qdd else None)
        self._grf = (self.DeclareVectorInputPort("grf", 4)
                     if self._split else None)
        self._cells = (self.DeclareVectorInputPort("load_cells", 4)
                       if load_cells else None)
        self._i_last = self.DeclareDiscreteState(NQ)
        self.num_calcs = 0
        self._cache = self.DeclareCacheEntry(
            "tau_int estimate and fault",
            ValueProducer(allocate=lambda: Value[object](None),
                          calc=self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket(),
                                   self.xd_ticket()})
        deps = {self._cache.ticket()}
        self.DeclareVectorOutputPort("tau_int_estimate", NQ, self._out_tau,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("fault", 1, self._out_fault,
                                     prerequisites_of_calc=deps)
        if self._split:
            self.DeclareVectorOutputPort(
                "tau_int_stances", 2 * NQ,
                lambda c, o: o.SetFromVector(self._cache.Eval(c).stances),
                prerequisites_of_calc=deps)
            self.DeclareVectorOutputPort(
                "load_cells_used", 4,
                lambda c, o: o.SetFromVector(self._cache.Eval(c).load),
                prerequisites_of_calc=deps)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update)

    @property
    def period(self) -> float:
        return self._period

    @property
    def method(self) -> str:
        return self._method

    @property
    def config(self) -> EstimatorConfig:
        return self._cfg

    def _calc(self, context: Context, value) -> None:
        self.num_calcs += 1
        qdd = self._qdd.Eval(context) if self._qdd is not None else NO_QDD
        last = context.get_discrete_state(self._i_last).get_value()
        if not self._split:
            value.set_value(estimate_dynamics(
                self._cfg, self._dyn.Eval(context), self._tau_j.Eval(context),
                float(self._gamma.Eval(context)[0]), qdd, last, self._step))
            return
        cells = (self._cells.Eval(context) if self._cells is not None
                 else np.full(4, np.nan))
        r = estimate_split_dynamics(
            self._cfg, self._dyn.Eval(context), self._tau_j.Eval(context),
            float(self._gamma.Eval(context)[0]), qdd, last,
            self._grf.Eval(context), cells, self._split_step)
        if self._cfg.load_cells and not r.used and not self._said_no_cells:
            self._said_no_cells = True
            warnings.warn(NO_LOAD_CELLS, RuntimeWarning, stacklevel=2)
        value.set_value(r)

    def _result(self, context: Context) -> EstimatorResult:
        return self._cache.Eval(context)

    def _out_tau(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self._result(context).tau_int)

    def _out_fault(self, context: Context, out: BasicVector) -> None:
        out.SetAtIndex(0, float(self._result(context).fault))

    def _update(self, context: Context, xd: DiscreteValues) -> None:
        xd.get_mutable_vector(self._i_last).SetFromVector(
            self._result(context).tau_int)
