"""`exo-drake dynamics`: print the whole-body dynamics at one posture."""

from __future__ import annotations

import argparse

import numpy as np

from exo_drake.config.params import load_params
from exo_drake.dynamics.whole_body import WholeBodyDynamics


def run(args: argparse.Namespace) -> int:
    params = load_params(args.params)
    wbd = WholeBodyDynamics(params)
    q, v = np.asarray(args.q), np.asarray(args.v)
    d = wbd.stance(args.side, q, v)
    np.set_printoptions(precision=4, suppress=True)
    print(f"{args.side} stance at q = {q} (θ0, LH, LK, RH, RK) [rad], "
          f"v = {v} [rad/s]")
    print("M [kg m^2] =\n", d.M)
    print("b [Nm]     =", d.b)
    print("g [Nm]     =", d.g)
    print("free-ankle Jacobian J =\n", wbd.free_ankle_jacobian(args.side, q))
    print(f"exo mass {params.exo_mass:.2f} kg, apparent rotor inertia "
          f"{params.drive.apparent_inertia:.3f} kg m^2")
    return 0
