"""The person's feed-forward learnt stride to stride (``person.learn_feedforward``):
iterative learning control from its own feedback::

    u_ff,k+1(b) = u_ff,k(b) + L · Q(ū_fb,k)(b)

per gait-phase bin b (``BINS`` per stride), ū_fb,k the mean feedback torque
of stride k in bin b, Q the circular [1 2 1]/4 low-pass, 0 < L < 1.
:class:`FeedforwardLearner` updates the table at each stride's end; a
Drake ``ZeroOrderHold`` holds its output (:func:`make_feedforward_learner`).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, DiagramBuilder

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from pydrake.systems.primitives import ZeroOrderHold

BINS = 100          # phase bins per stride (30 ms at the 3 s stride)
Q_KERNEL = np.array([0.25, 0.5, 0.25])


def circular_lowpass(x: np.ndarray) -> np.ndarray:
    """Q: zero-phase [1 2 1]/4 smoothing along axis 0, periodic."""
    return (Q_KERNEL[0] * np.roll(x, 1, axis=0) + Q_KERNEL[1] * x
            + Q_KERNEL[2] * np.roll(x, -1, axis=0))


def ilc_update(table: np.ndarray, fb_sum: np.ndarray, counts: np.ndarray,
               gain: float) -> np.ndarray:
    """One stride's learning step (module doc). Bins not sampled in the
    stride (none at the 3 ms period and 30 ms bins) learn nothing."""
    mean = fb_sum / np.maximum(counts, 1)[:, None]
    mean[counts == 0] = 0.0
    return table + gain * circular_lowpass(mean)


def interpolate_table(table: np.ndarray, phase: float) -> np.ndarray:
    """The table (bins x n, values at the bin centres) at ``phase``, linear
    between bin centres, periodic."""
    n = len(table)
    x = (phase % 1.0) * n - 0.5
    i0 = int(np.floor(x))
    f = x - i0
    return (1.0 - f) * table[i0 % n] + f * table[(i0 + 1) % n]


class FeedforwardLearner(ExoLeafSystem):
    """ILC of the leg joints' feed-forward (module doc).

    .. pydrake_system::

        name: FeedforwardLearner
        input_ports:
        - feedback_torque
        output_ports:
        - learned_feedforward

    Input port feedback_torque (n); output port learned_feedforward (n),
    to be held by a ZeroOrderHold of the same ``period``. Discrete state:
    the table (BINS x n), this stride's sums and counts, the stride index.
    """

    def __init__(self, *, stride_period: float, period: float,
                 learning_gain: float, n: int = 6):
        super().__init__()
        self._T = float(stride_period)
        self._h = float(period)
        self._L = float(learning_gain)
        self._n = n
        self._u = self.DeclareVectorInputPort("feedback_torque", n)
        self._table = self.DeclareDiscreteState(BINS * n)
        self._sum = self.DeclareDiscreteState(BINS * n)
        self._count = self.DeclareDiscreteState(BINS)
        self._stride = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "learned_feedforward", n, self._calc_output,
            {self.time_ticket(), self.xd_ticket()})

    def table(self, context) -> np.ndarray:
        """The learnt feed-forward (BINS x n) [N m] at bin centres."""
        return context.get_discrete_state(self._table).get_value().reshape(
            BINS, self._n)

    def strides_learnt(self, context) -> int:
        return int(context.get_discrete_state(self._stride).get_value()[0])

    def _update(self, context, discrete_state):
        t = context.get_time()
        k = int(np.floor(t / self._T + 1e-9))
        table = self.table(context)
        sums = context.get_discrete_state(self._sum).get_value().reshape(
            BINS, self._n).copy()
        counts = context.get_discrete_state(self._count).get_value().copy()
        if k > self.strides_learnt(context):   # a stride ended: learn
            table = ilc_update(table, sums, counts, self._L)
            sums[:] = 0.0
            counts[:] = 0.0
            discrete_state.set_value(self._table, table.ravel())
            discrete_state.set_value(self._stride, [float(k)])
        b = min(int((t / self._T - k) * BINS), BINS - 1)
        sums[b] += self._u.Eval(context)
        counts[b] += 1.0
        discrete_state.set_value(self._sum, sums.ravel())
        discrete_state.set_value(self._count, counts)

    def _calc_output(self, context, out: BasicVector):
        phase = (context.get_time() + 0.5 * self._h) / self._T
        out.SetFromVector(interpolate_table(self.table(context), phase))


def make_feedforward_learner(*, stride_period: float, period: float,
                             learning_gain: float, n: int = 6):
    """The learner and its ZeroOrderHold (module doc). Input port
    feedback_torque (n), output port learned_feedforward (n)."""
    b = DiagramBuilder()
    learner = b.AddNamedSystem("learner", FeedforwardLearner(
        stride_period=stride_period, period=period,
        learning_gain=learning_gain, n=n))
    hold = b.AddNamedSystem("hold", ZeroOrderHold(period, n))
    b.Connect(learner.get_output_port(), hold.get_input_port())
    b.ExportInput(learner.get_input_port(), "feedback_torque")
    b.ExportOutput(hold.get_output_port(), "learned_feedforward")
    d = b.Build()
    d.set_name("feedforward_learning")
    return d


def stride_tracking_error(t: np.ndarray, human_q: np.ndarray,
                          ref) -> np.ndarray:
    """The learning's convergence measure: RMS of the person's leg joint
    angles against its reference [deg] per complete stride k (samples with
    t in [kT, (k+1)T)), shape (strides, 6) in LEG_JOINTS order.
    ``human_q``: (N, 6) logged ``human_q``; ``ref``: the GaitReference."""
    t = np.asarray(t, float)
    q_ref = np.array([ref.evaluate(ti)[0][3:9] for ti in t])
    err = np.degrees(np.asarray(human_q) - q_ref)
    k = np.floor(t / ref.period + 1e-9).astype(int)
    dt = t[1] - t[0] if len(t) > 1 else 0.0
    n = int(np.floor((t[-1] + dt) / ref.period + 1e-9)) if len(t) else 0
    return np.array([np.sqrt(np.mean(err[k == i] ** 2, axis=0))
                     for i in range(n)]).reshape(n, 6)
