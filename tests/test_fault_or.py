"""FaultOr: bitwise OR of Fault masks carried as floats."""

import pytest

from exo_drake.control.blocks.fault_or import FaultOr, fault_bits
from exo_drake.ports import Fault


def test_or_of_inputs():
    s = FaultOr(3)
    ctx = s.CreateDefaultContext()
    for i, val in enumerate((Fault.GRF_INVALID,
                             Fault.QP_FAILED | Fault.GRF_INVALID,
                             Fault.NONE)):
        s.GetInputPort(f"fault_{i}").FixValue(ctx, [float(val)])
    # 1 | (4 | 1) | 0 = 5
    assert s.GetOutputPort("fault").Eval(ctx)[0] == 5.0


def test_invalid_encodings_contribute_nothing():
    assert fault_bits(float("nan")) == 0
    assert fault_bits(-3.0) == 0
    assert fault_bits(64.0) == Fault.COMMAND_CLIPPED


def test_needs_an_input():
    with pytest.raises(ValueError, match="num_inputs"):
        FaultOr(0)
