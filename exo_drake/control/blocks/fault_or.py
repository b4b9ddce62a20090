"""Bitwise OR of Fault masks (exo_drake.ports.Fault) carried as floats.

Input ports ``fault_0`` … ``fault_{n-1}`` (1 each), output ``fault`` (1):
the OR of the inputs' bits. A non-finite or negative input (never produced
by this project's systems) contributes no bits. Stateless, direct
feedthrough; the controller Diagrams export its output as ``fault``.

One implementation: :func:`fault_bits_core` (compiled); the LeafSystem and
the fused WECC tick call it.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.dynamics.jit import F8, I8, R1, core, kernel


@core
def fault_bits_core(x):
    """A Fault mask from its float encoding (0 for NaN/inf/negative or
    beyond 2**53)."""
    if not math.isfinite(x) or x < 0 or x > 9.0e15:
        return 0
    return int(round(x))


_bits = kernel(I8(F8))(fault_bits_core)


@kernel(F8(R1))
def fault_or_tick(masks):
    """The OR of the masks (floats) as a float."""
    bits = 0
    for i in range(masks.shape[0]):
        bits |= fault_bits_core(masks[i])
    return float(bits)


def fault_bits(x: float) -> int:
    """A Fault mask from its float encoding (0 for NaN/inf/negative)."""
    return int(_bits(float(x)))


class FaultOr(ExoLeafSystem):
    """OR of ``num_inputs`` fault masks (see the module docstring).

    .. pydrake_system::

        name: FaultOr
        input_ports:
        - fault_0
        - ...
        - fault_<num_inputs - 1>
        output_ports:
        - fault
    """

    def __init__(self, num_inputs: int) -> None:
        super().__init__()
        if num_inputs < 1:
            raise ValueError(f"num_inputs: must be >= 1, got {num_inputs}")
        self._step = fault_or_tick.entry()
        self._ins = [self.DeclareVectorInputPort(f"fault_{i}", 1)
                     for i in range(num_inputs)]
        self._buf = np.zeros(num_inputs)
        self.DeclareVectorOutputPort(
            "fault", 1, self._calc,
            prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context: Context, out: BasicVector) -> None:
        buf = self._buf
        for i, port in enumerate(self._ins):
            buf[i] = port.Eval(context)[0]
        out.SetAtIndex(0, self._step(buf))
