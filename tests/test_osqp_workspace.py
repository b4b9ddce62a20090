"""qp_formulation.OsqpWorkspace (both QPs' persistent OSQP problem): its
updates and solves through osqp's extension object give what osqp's
Python interface gives, bit for bit, on the same sequence of problems and
warm starts, with bounds at ±inf (clipped to ±OSQP_INFTY as the interface
clips them)."""

import numpy as np
import osqp
import scipy.sparse as sparse

from exo_drake.control.blocks.closed_chain import NC, NX
from exo_drake.control.blocks.qp_formulation import OSQP_SETTINGS, OsqpWorkspace


def _problem(rng):
    m = rng.normal(size=(NX, NX))
    P = sparse.csc_matrix(np.triu(m @ m.T + np.eye(NX)))
    A = sparse.csc_matrix(rng.normal(size=(NC, NX)))
    q = rng.normal(size=NX)
    lo = -np.abs(rng.normal(size=NC)) - 0.5
    hi = np.abs(rng.normal(size=NC)) + 0.5
    lo[:3], hi[3:5] = -np.inf, np.inf        # one-sided rows
    return P, q, A, lo, hi


def test_workspace_solves_as_the_interface_bit_for_bit():
    rng = np.random.default_rng(7)
    P, q, A, lo, hi = _problem(rng)
    ours = OsqpWorkspace(P, q, A, lo, hi)
    ref = osqp.OSQP()
    ref.setup(P, q, A, lo, hi, **OSQP_SETTINGS)
    for k in range(12):
        P2, q2, A2, lo2, hi2 = _problem(rng)
        # Same pattern: only the values change, in CSC order.
        Px, Ax = P2.data, A2.data
        if k % 3 == 0:       # a warm start before the update (paper QP)
            x0, y0 = rng.normal(size=NX), np.zeros(NC)
            ours.warm_start(x0, y0)
            ref.warm_start(x=x0, y=y0)
        ours.update(q=q2, lo=lo2, hi=hi2, Px=Px, Ax=Ax)
        ref.update(q=q2, l=lo2, u=hi2, Px=Px, Ax=Ax)
        if k % 3 == 1:       # ... or after it (closed chain)
            x0, y0 = np.zeros(NX), np.zeros(NC)
            ours.warm_start(x0, y0)
            ref.warm_start(x=x0, y=y0)
        x, status, iters = ours.solve()
        res = ref.solve(raise_error=False)
        assert status == res.info.status_val == 1          # solved
        assert iters == res.info.iter > 0
        assert np.array_equal(x, np.asarray(res.x))
        # the solution respects the one-sided rows' finite bounds
        Ad = A2.toarray()
        assert np.all(Ad[3:5] @ x >= lo2[3:5] - 1e-4)
        assert np.all(Ad[:3] @ x <= hi2[:3] + 1e-4)
