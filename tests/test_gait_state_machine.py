"""GaitStateMachine: Fig. 2 states, 150 ms debounce, α (eq. 8), γ (eq. 18),
flight on zero force, GRF faults, FSR mode."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from exo_drake.control.blocks.gait_state_machine import (GaitConfig,
                                                         GaitMemory,
                                                         GaitStateMachine,
                                                         classify_contact,
                                                         gait_update)
from exo_drake.config.params import ParamError, load_params, validate
from exo_drake.ports import Fault, GaitState

FL, LS, RS, DS = (GaitState.FLIGHT, GaitState.LEFT_STANCE,
                  GaitState.RIGHT_STANCE, GaitState.DOUBLE_STANCE)


@pytest.fixture(scope="module")
def params():
    return load_params()


def with_gait(params, **kw):
    return dc.replace(params, gait=dc.replace(params.gait, **kw))


class Ticker:
    """Drives the LeafSystem tick by tick through its context."""

    def __init__(self, system):
        self.s = system
        self.ctx = system.CreateDefaultContext()
        self.k = 0

    def tick(self, left, right):
        """Runs the periodic update at t = k * period with these GRFs."""
        self.ctx.SetTime(self.k * self.s.period)
        self.s.GetInputPort("grf_left").FixValue(self.ctx, np.asarray(
            left, dtype=float))
        self.s.GetInputPort("grf_right").FixValue(self.ctx, np.asarray(
            right, dtype=float))
        xd = self.s.EvalUniquePeriodicDiscreteUpdate(self.ctx)
        self.ctx.SetDiscreteState(xd)
        self.k += 1
        return self.out()

    def out(self):
        def get(n):
            return float(self.s.GetOutputPort(n).Eval(self.ctx)[0])

        return dict(state=GaitState(int(get("gait_state"))),
                    alpha=get("alpha"), gamma=get("gamma"),
                    fault=int(get("fault")))


def test_ports_and_default_outputs(params):
    s = GaitStateMachine(params)
    assert s.GetInputPort("grf_left").size() == 2
    assert s.GetInputPort("grf_right").size() == 2
    for name in ("gait_state", "alpha", "gamma", "fault"):
        assert s.GetOutputPort(name).size() == 1
    out = Ticker(s).out()
    # Documented default: double stance, α = 0.5, γ = 0, no fault.
    assert out == dict(state=DS, alpha=0.5, gamma=0.0, fault=0)
    # Outputs are state, not computed from inputs: no feedthrough.
    assert not s.HasAnyDirectFeedthrough()
    assert s.period == pytest.approx(0.003)


def test_scripted_sequence_ratio_mode(params):
    # Debounce off so every tick may change state; F_lim = 0.1 * total.
    t = Ticker(GaitStateMachine(with_gait(params, debounce=0.0)))
    script = [
        ((0, 400), (0, 300), DS),   # both far above 0.1 * 700 = 70 N
        ((0, 650), (0, 80), DS),    # 80 > 0.1 * 730 = 73
        ((0, 650), (0, 70), LS),    # 70 < 0.1 * 720 = 72: right foot off
        ((0, 700), (0, 0), LS),
        ((0, 300), (0, 300), DS),
        ((0, 5), (0, 700), RS),     # 5 < 70.5
        ((0, 0), (0, 0), FL),       # zero total force
        ((0, 10), (0, 9), FL),      # 19 N < flight_force 20 N
        ((0, 15), (0, 10), DS),     # 25 N >= 20 N, both > 2.5 N
        ((0, 0), (0, 700), RS),
    ]
    for left, right, expected in script:
        assert t.tick(left, right)["state"] == expected, (left, right)


def test_scripted_sequence_absolute_mode(params):
    p = with_gait(params, debounce=0.0, f_lim_mode="absolute",
                  f_lim_absolute=50.0)
    t = Ticker(GaitStateMachine(p))
    script = [
        ((0, 650), (0, 45), LS),    # 45 < 50 N
        ((0, 650), (0, 55), DS),    # 55 > 50 N
        ((0, 45), (0, 650), RS),
        ((0, 30), (0, 30), FL),     # 60 N total >= 20 N, but neither > 50 N
        ((0, 60), (0, 30), LS),
    ]
    for left, right, expected in script:
        assert t.tick(left, right)["state"] == expected, (left, right)


def test_debounce_defers_a_change_to_150_ms(params):
    t = Ticker(GaitStateMachine(params))  # debounce 0.150 s, period 3 ms
    lstance, dstance = ((0, 700), (0, 0)), ((0, 400), (0, 300))
    # k = 0 (t = 0): first change after start-up is immediate: DS -> LS.
    assert t.tick(*lstance)["state"] == LS
    for _ in range(1, 20):            # k = 1..19, t < 60 ms
        assert t.tick(*lstance)["state"] == LS
    # k = 20..49: t = 60..147 ms after the change; DS is asked for but
    # deferred.
    for k in range(20, 50):
        assert t.tick(*dstance)["state"] == LS, k
    # k = 50: t = 150 ms -> the deferred change happens.
    assert t.tick(*dstance)["state"] == DS
    assert t.s.memory(t.ctx).t_change == pytest.approx(0.150)
    # A one-tick flicker 30 ms later (k = 60) is ignored altogether.
    for _ in range(51, 60):
        t.tick(*dstance)
    assert t.tick(*lstance)["state"] == DS
    assert t.tick(*dstance)["state"] == DS
    # k = 110 (t = 330 ms, 180 ms after the last change): immediate change.
    for _ in range(62, 110):
        assert t.tick(*dstance)["state"] == DS
    assert t.tick(*lstance)["state"] == LS
    assert t.s.memory(t.ctx).t_change == pytest.approx(0.330)


def test_alpha_values(params):
    t = Ticker(GaitStateMachine(with_gait(params, debounce=0.0)))
    # Double stance: eq. 8, α = 300 / (300 + 100) = 0.75.
    assert t.tick((0, 300), (0, 100))["alpha"] == pytest.approx(0.75)
    # α = 150 / (150 + 450) = 0.25.
    assert t.tick((0, 150), (0, 450))["alpha"] == pytest.approx(0.25)
    # Left stance: α = 1 even though the right foot carries 30 N (< 80.0).
    assert t.tick((0, 770), (0, 30))["alpha"] == 1.0
    assert t.tick((0, 10), (0, 700))["alpha"] == 0.0   # right stance
    t.tick((0, 200), (0, 600))                          # DS, α = 0.25
    out = t.tick((0, 0), (0, 0))                        # flight: hold 0.25
    assert out["state"] == FL and out["alpha"] == pytest.approx(0.25)


def test_gamma_values(params):
    t = Ticker(GaitStateMachine(with_gait(params, debounce=0.0)))
    # Eq. 18: γ = F_lx / F_ly = -50 / 400 = -0.125 (braking at heel strike).
    assert t.tick((-50, 400), (20, 300))["gamma"] == pytest.approx(-0.125)
    assert t.tick((60, 300), (0, 300))["gamma"] == pytest.approx(0.2)
    # Bounded: 600 / 400 = 1.5 -> 1.0 (gamma_max).
    assert t.tick((600, 400), (0, 300))["gamma"] == 1.0
    assert t.tick((-600, 400), (0, 300))["gamma"] == -1.0
    # F_ly = 0.5 N < 1 N: γ = 0 instead of 5 / 0.5.
    assert t.tick((5, 0.5), (0, 700))["gamma"] == 0.0
    # A custom bound.
    t2 = Ticker(GaitStateMachine(params, gamma_max=0.3))
    assert t2.tick((200, 400), (0, 300))["gamma"] == pytest.approx(0.3)


def test_fsr_mode_gamma_zero(params):
    for s in (GaitStateMachine(params, use_horizontal_grf=False),
              GaitStateMachine(with_gait(params, use_horizontal_grf=False))):
        t = Ticker(s)
        out = t.tick((-50, 400), (20, 300))
        assert out["gamma"] == 0.0 and out["state"] == DS
        assert out["alpha"] == pytest.approx(400 / 700)
        # Horizontal inputs are ignored: NaN there is not a fault.
        assert t.tick((np.nan, 400), (np.inf, 300))["fault"] == 0
    # The explicit argument overrides params.
    s = GaitStateMachine(with_gait(params, use_horizontal_grf=False),
                         use_horizontal_grf=True)
    assert Ticker(s).tick((-50, 400), (0, 300))["gamma"] == pytest.approx(
        -0.125)


def test_flight_on_zero_force(params):
    t = Ticker(GaitStateMachine(params))
    out = t.tick((0, 0), (0, 0))
    # No 0/0: α holds the default 0.5, γ = 0, no fault.
    assert out == dict(state=FL, alpha=0.5, gamma=0.0, fault=0)


def test_fault_on_nan_holds_last_valid_reading(params):
    t = Ticker(GaitStateMachine(with_gait(params, debounce=0.0)))
    t.tick((10, 300), (0, 100))                   # valid: DS, α = 0.75
    out = t.tick((np.nan, np.nan), (0, 100))      # left NaN: hold (10, 300)
    assert out["fault"] == int(Fault.GRF_INVALID)
    assert out["state"] == DS and out["alpha"] == pytest.approx(0.75)
    assert out["gamma"] == pytest.approx(10 / 300)
    assert t.s.memory(t.ctx).grf == (10.0, 300.0, 0.0, 100.0)
    # inf is treated like NaN; right vertical held at 100 N.
    out = t.tick((10, 300), (0, np.inf))
    assert out["fault"] == int(Fault.GRF_INVALID)
    assert out["alpha"] == pytest.approx(0.75)
    # A valid tick clears the bit (not latched).
    out = t.tick((0, 100), (0, 300))
    assert out["fault"] == 0 and out["alpha"] == pytest.approx(0.25)
    for name in ("gait_state", "alpha", "gamma", "fault"):
        assert np.isfinite(t.s.GetOutputPort(name).Eval(t.ctx)[0])


def test_fault_on_negative_vertical_clamps_to_zero(params):
    t = Ticker(GaitStateMachine(with_gait(params, debounce=0.0)))
    out = t.tick((0, 600), (0, -30))       # right clamped to 0 -> LS
    assert out["fault"] == int(Fault.GRF_INVALID)
    assert out["state"] == LS and out["alpha"] == 1.0
    assert t.s.memory(t.ctx).grf[3] == 0.0
    # Both negative: clamped to 0 -> flight.
    out = t.tick((0, -5), (0, -5))
    assert out["state"] == FL and out["fault"] == int(Fault.GRF_INVALID)
    # Negative horizontal force is legitimate (braking): no fault.
    assert t.tick((-80, 600), (0, 100))["fault"] == 0
    # With a tolerance, small negative noise is clamped silently.
    t2 = Ticker(GaitStateMachine(params, negative_force_tolerance=2.0))
    assert t2.tick((0, 600), (0, -1.5))["fault"] == 0
    assert t2.tick((0, 600), (0, -2.5))["fault"] == int(Fault.GRF_INVALID)


def test_runs_in_simulator(params):
    s = GaitStateMachine(params)
    sim = Simulator(s)
    ctx = sim.get_mutable_context()
    s.GetInputPort("grf_left").FixValue(ctx, [0.0, 700.0])
    s.GetInputPort("grf_right").FixValue(ctx, [0.0, 0.0])
    sim.AdvanceTo(0.1)
    assert s.GetOutputPort("gait_state").Eval(ctx)[0] == float(LS)
    # Right heel strike at 0.1 s, only 100 ms after the change at t = 0: the
    # DS change waits for the tick at t >= 0.150 s.
    s.GetInputPort("grf_right").FixValue(ctx, [-40.0, 400.0])
    sim.AdvanceTo(0.145)
    assert s.GetOutputPort("gait_state").Eval(ctx)[0] == float(LS)
    sim.AdvanceTo(0.2)
    assert s.GetOutputPort("gait_state").Eval(ctx)[0] == float(DS)
    assert s.GetOutputPort("alpha").Eval(ctx)[0] == pytest.approx(700 / 1100)
    assert s.memory(ctx).t_change == pytest.approx(0.150, abs=1e-9)


def test_pure_logic_matches_system(params):
    cfg = GaitConfig.from_params(params)
    assert classify_contact(400, 300, cfg) == DS
    assert classify_contact(0, 0, cfg) == FL
    mem = gait_update(GaitMemory(), (0, 700), (0, 0), 0.0, cfg)
    assert mem.state == LS and mem.t_change == 0.0 and mem.alpha == 1.0
    t = Ticker(GaitStateMachine(params))
    t.tick((0, 700), (0, 0))
    assert t.s.memory(t.ctx) == mem


def test_bad_arguments(params):
    with pytest.raises(ValueError, match="gamma_max"):
        GaitStateMachine(params, gamma_max=0.0)
    with pytest.raises(ValueError, match="negative_force_tolerance"):
        GaitStateMachine(params, negative_force_tolerance=-1.0)
    # the params are checked where they are made, not by the block
    with pytest.raises(ParamError, match="gait.f_lim_mode: must be one of "
                       r"\['ratio', 'absolute'\], got 'percent'"):
        validate(with_gait(params, f_lim_mode="percent"))
