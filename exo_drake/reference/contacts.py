"""The sensor sampler's contact sums, contact by contact through pydrake's
``ContactResults`` (tests only): the oracle
:class:`~exo_drake.station.contact_totals.ContactTotals` is held to, bit
for bit, on walks (tests/test_contact_totals.py). Production code does not
import this module."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import ContactResults


def contact_totals_reference(plant, results: ContactResults, *, left_bodies,
                             right_bodies, plates=(), shoes=()
                             ) -> tuple[np.ndarray, np.ndarray]:
    """(grf (4), shoe (6)) of :class:`~exo_drake.station.contact_totals.
    ContactTotals` from ``results``, one point contact at a time in their
    order: the ground's [Fx, Fz] on each side's bodies, the shoe's [Fx, Fz,
    My about the world origin, about -y] on each footplate."""
    side = {int(b.index()): 0 for b in left_bodies}
    side.update({int(b.index()): 1 for b in right_bodies})
    world = int(plant.world_body().index())
    plate = {int(b.index()): k for k, b in enumerate(plates)}
    shoe = {int(b.index()): k for k, b in enumerate(shoes)}
    f = [0.0, 0.0, 0.0, 0.0]
    w = [0.0] * 6
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        a, b = int(info.bodyA_index()), int(info.bodyB_index())
        if a == world and b in side:
            k, sign = 2 * side[b], 1.0
        elif b == world and a in side:
            k, sign = 2 * side[a], -1.0
        else:
            # Shoe on plate: the force on the plate (body A or B).
            if a in plate and b in shoe:
                k, sign = 3 * plate[a], -1.0
            elif b in plate and a in shoe:
                k, sign = 3 * plate[b], 1.0
            else:
                continue
            fx, _, fz = info.contact_force().tolist()   # on body B
            px, _, pz = info.contact_point().tolist()
            fx, fz = sign * fx, sign * fz
            w[k] += fx
            w[k + 1] += fz
            # Moment about -y of f at p: -(p x f)_y = px fz - pz fx.
            w[k + 2] += px * fz - pz * fx
            continue
        fx, _, fz = info.contact_force().tolist()   # on body B
        f[k] += sign * fx
        f[k + 1] += sign * fz
    return np.array(f), np.array(w)
