"""The ground's and the shoes' forces on each footplate, summed from the
plant's point contacts in one kernel.

pydrake reads a ``ContactResults`` only contact by contact, about seven
binding calls each (the record, both body indices, the force, the point),
which was the largest part of the sensor sampler's Python
(docs/performance.md, "The contact pass in Drake's C++"). Here Drake's C++
does the pass: a ``ContactResultsToLcmSystem`` writes the contact results
into one ``lcmt_contact_results_for_viz`` (per point contact the two
bodies' names, the contact point, the force on body B and the normal, as
doubles), Drake's C++ LCM serializer packs it into bytes (LCM's encoding:
big-endian, an 8-byte fingerprint, then the fields in order), and
:func:`contact_totals_kernel` sums the bytes' forces per side in the
contacts' order: the same values, summed in the same order, as the
contact-by-contact pass (:func:`exo_drake.reference.contacts.
contact_totals_reference`, which tests/test_contact_totals.py holds this
to, bit for bit, on walks).
"""

from __future__ import annotations

import logging

import numpy as np
from drake import lcmt_contact_results_for_viz
from pydrake.multibody.plant import ContactResultsToLcmSystem
from pydrake.systems import lcm as systems_lcm

from exo_drake.dynamics.jit import C1, I1, U1, Tuple, core, kernel

# A name's roles, columns of ``ContactTotals.codes`` (-1: none).
WORLD, SIDE, PLATE, SHOE = range(4)
_FINGERPRINT_AND_TIMESTAMP = 16   # bytes before the contacts' count


def body_message_name(body) -> str:
    """A body's name in ContactResultsToLcmSystem's message (constructed
    without a SceneGraph): ``name(model instance index)``."""
    return f"{body.name()}({int(body.model_instance())})"


def contact_message_system(plant) -> ContactResultsToLcmSystem:
    """A ``ContactResultsToLcmSystem`` of ``plant``. Its constructor warns
    that bodies with several collision geometries are unclear in a contact
    visualizer (names by body, not by geometry); here the message is read,
    not drawn, and the body names are what the sums need, so the warning is
    held back."""
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.ERROR)
    try:
        return ContactResultsToLcmSystem(plant)
    finally:
        drake_log.setLevel(level)


def message_serializer():
    """Drake's C++ serializer of ``lcmt_contact_results_for_viz`` (the one
    ``LcmPublisherSystem.Make(..., use_cpp_serializer=True)`` uses)."""
    make = getattr(systems_lcm, "_Serializer_", None)
    if make is None:
        raise RuntimeError("pydrake.systems.lcm has no C++ LCM serializers; "
                           "the contact sums need Drake's C++ serializer of "
                           "lcmt_contact_results_for_viz")
    return make[lcmt_contact_results_for_viz]()


@core
def _int32(buf, pos):
    """The big-endian int32 at ``buf[pos:pos + 4]``."""
    v = (np.int64(buf[pos]) << 24) | (np.int64(buf[pos + 1]) << 16) \
        | (np.int64(buf[pos + 2]) << 8) | np.int64(buf[pos + 3])
    return v - (np.int64(1) << 32) if v >= (np.int64(1) << 31) else v


@core
def _double(buf, pos, scratch, value):
    """The big-endian float64 at ``buf[pos:pos + 8]`` (through ``scratch``,
    8 bytes, and ``value``, its float64 view)."""
    for i in range(8):
        scratch[i] = buf[pos + 7 - i]
    return value[0]


@core
def _name(buf, pos, names, starts):
    """(the index in ``names`` of the LCM string at ``pos``, or -1; the
    position after it). An LCM string: int32 length with the terminating
    zero byte, the bytes, the zero."""
    n = _int32(buf, pos)
    first = pos + 4
    found = -1
    for j in range(starts.shape[0] - 1):
        a, b = starts[j], starts[j + 1]
        if b - a != n - 1:
            continue
        same = True
        for i in range(n - 1):
            if names[a + i] != buf[first + i]:
                same = False
                break
        if same:
            found = j
            break
    return found, first + n


@core
def _role(codes, j, column):
    """Name ``j``'s role ``column`` (-1 for a name not in the table)."""
    return codes[4 * j + column] if j >= 0 else -1


@core
def contact_totals_core(buf, names, starts, codes):
    """(grf (4), shoe (6)) of :class:`ContactTotals` from the serialized
    message ``buf``; ``names`` the known bodies' names concatenated,
    ``starts`` their offsets (one more than names), ``codes`` four roles
    per name (WORLD, SIDE, PLATE, SHOE; -1 none)."""
    f = np.zeros(4)
    w = np.zeros(6)
    scratch = np.empty(8, np.uint8)
    value = scratch.view(np.float64)
    pos = _FINGERPRINT_AND_TIMESTAMP
    count = _int32(buf, pos)
    pos += 4
    for _ in range(count):
        pos += 8                                   # the contact's timestamp
        a, pos = _name(buf, pos, names, starts)    # body A
        b, pos = _name(buf, pos, names, starts)    # body B
        px = _double(buf, pos, scratch, value)
        pz = _double(buf, pos + 16, scratch, value)
        fx = _double(buf, pos + 24, scratch, value)   # on body B
        fz = _double(buf, pos + 40, scratch, value)
        pos += 72                                  # point, force, normal
        if _role(codes, a, WORLD) == 1 and _role(codes, b, SIDE) >= 0:
            k, sign = 2 * _role(codes, b, SIDE), 1.0
        elif _role(codes, b, WORLD) == 1 and _role(codes, a, SIDE) >= 0:
            k, sign = 2 * _role(codes, a, SIDE), -1.0
        else:
            # Shoe on plate: the force on the plate (body A or B).
            if _role(codes, a, PLATE) >= 0 and _role(codes, b, SHOE) >= 0:
                k, sign = 3 * _role(codes, a, PLATE), -1.0
            elif _role(codes, b, PLATE) >= 0 and _role(codes, a, SHOE) >= 0:
                k, sign = 3 * _role(codes, b, PLATE), 1.0
            else:
                continue
            gx, gz = sign * fx, sign * fz
            w[k] += gx
            w[k + 1] += gz
            # Moment about -y of f at p: -(p x f)_y = px fz - pz fx.
            w[k + 2] += px * gz - pz * gx
            continue
        f[k] += sign * fx
        f[k + 1] += sign * fz
    return f, w


contact_totals_kernel = kernel(Tuple((C1, C1))(U1, U1, I1, I1))(
    contact_totals_core)


class ContactTotals:
    """Ground reaction and shoe-footplate wrench on each side, summed from
    the plant's point contacts (module docstring).

    ``(message) -> (grf, shoe)`` for the ``AbstractValue`` of the
    ``ContactResultsToLcmSystem``'s output (:meth:`message_model`): grf (4)
    = [F_left_x, F_left_z, F_right_x, F_right_z] [N], the ground's force on
    that side's footplate (the person's shoe touches only the plate) --
    what a force plate under the foot measures; shoe (6) = per side [Fx,
    Fz, My] the shoe applies to the exo's footplate: world x/z force [N]
    and moment about the world origin, about -y (the planar sign of every
    wrench here) [N m].
    """

    def __init__(self, plant, *, left_bodies, right_bodies, plates=(),
                 shoes=()):
        roles: dict[str, list[int]] = {}

        def role(body, column, value):
            roles.setdefault(body_message_name(body), [-1, -1, -1, -1])[
                column] = value
        role(plant.world_body(), WORLD, 1)
        for side, bodies in enumerate((left_bodies, right_bodies)):
            for body in bodies:
                role(body, SIDE, side)
        for k, body in enumerate(plates):
            role(body, PLATE, k)
        for k, body in enumerate(shoes):
            role(body, SHOE, k)
        encoded = [name.encode() for name in roles]
        self.names = np.frombuffer(b"".join(encoded), np.uint8)
        self.starts = np.cumsum([0] + [len(e) for e in encoded]).astype(
            np.int64)
        self.codes = np.array([c for r in roles.values() for c in r],
                              np.int64)
        self._serializer = message_serializer()
        self._kernel = contact_totals_kernel.entry()

    def message_model(self):
        """The model value of an input port taking the message."""
        return self._serializer.CreateDefaultValue()

    def serialize(self, message) -> np.ndarray:
        """The message's bytes (Drake's C++ serializer)."""
        return np.frombuffer(self._serializer.Serialize(message), np.uint8)

    def table(self) -> tuple:
        """The kernel's name table after the bytes: (names, starts, codes)."""
        return self.names, self.starts, self.codes

    def __call__(self, message) -> tuple[np.ndarray, np.ndarray]:
        return self._kernel(self.serialize(message), *self.table())
