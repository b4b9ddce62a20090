"""The footplates' load cells (station/load_cells.py): the reading and its
errors, and the station's ports."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from exo_drake.config.scenario import ScenarioError, load_scenario
from exo_drake.station import make_station
from exo_drake.station.load_cells import LoadCellModel, load_cell_reading

SHOE = np.array([12.0, -400.0, 3.0, -20.0, -150.0, 1.0])   # [Fx, Fz, M] per side
STRAP = np.array([-2.0, 5.0, 1.0, -8.0])                    # [Fx, Fz] per side
TRUE = np.array([10.0, -395.0, -19.0, -158.0])              # shoe + strap


def test_an_ideal_cell_reads_the_shoe_plus_the_strap():
    m = LoadCellModel.make(present=True, noise_std=0.0, accuracy=0.0,
                           crosstalk=0.0)
    np.testing.assert_array_equal(
        load_cell_reading(m, SHOE, STRAP, np.zeros(4)), TRUE)


def test_no_cells_read_nan():
    m = LoadCellModel.make(present=False)
    assert np.isnan(load_cell_reading(m, SHOE, STRAP, np.zeros(4))).all()


def test_errors_of_the_data_sheet_class():
    """Offsets within ±0.5 % of 2 kN (10 N), crosstalk 1 % of the other
    axis with a drawn sign, noise σ times the unit draw; the same seed
    the same errors, another seed other ones."""
    m = LoadCellModel.make(present=True, seed=3, range_n=2000.0,
                           accuracy=0.005, crosstalk=0.01, noise_std=2.0)
    assert np.all(np.abs(m.offset) <= 10.0) and np.any(m.offset != 0.0)
    np.testing.assert_array_equal(np.abs(m.crosstalk), 0.01)
    noise = np.array([1.0, -0.5, 0.0, 2.0])
    other = TRUE[[1, 0, 3, 2]]
    np.testing.assert_allclose(
        load_cell_reading(m, SHOE, STRAP, noise),
        TRUE + m.crosstalk * other + m.offset + 2.0 * noise, atol=1e-12)
    again = LoadCellModel.make(present=True, seed=3)
    np.testing.assert_array_equal(again.offset, m.offset)
    assert np.any(LoadCellModel.make(present=True, seed=4).offset != m.offset)
    with pytest.raises(ScenarioError, match="sensors.load_cells.noise_std: "
                       "must be in"):
        load_scenario(None, ["sensors.load_cells.noise_std=-1"])


def test_station_ports_read_the_persons_load_on_each_footplate():
    """Noiseless cells in a walking station: each port is the shoe's force
    on that footplate plus the strap's (the station's own truth ports of
    the same sample), from the static load of the initial posture at t = 0
    (the person's weight on the two plates, down); a station without load
    cells reads NaN."""
    sc = load_scenario(None, ["duration=1", "sensors.load_cells.enabled=true",
                              "sensors.load_cells.noise_std=0",
                              "sensors.load_cells.accuracy=0",
                              "sensors.load_cells.crosstalk=0"])
    st = make_station(sc)
    d = st.diagram
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    d.GetInputPort("motor_torque").FixValue(ctx, np.zeros(4))
    st.set_initial_state(ctx, 0.0)
    sim.Initialize()

    def cells():
        return np.r_[d.GetOutputPort("load_cell_left").Eval(ctx),
                     d.GetOutputPort("load_cell_right").Eval(ctx)]
    c0 = cells()
    w = 9.81 * (1 - sc.person.rail_weight_support) * sc.subject.body_mass
    assert c0[1] + c0[3] == pytest.approx(-w)
    np.testing.assert_allclose(c0, st.initial_load_cells(0.0))
    for t in (0.3, 0.6):
        sim.AdvanceTo(t)
        shoe = d.GetOutputPort("shoe_wrench").Eval(ctx)
        cw = d.GetOutputPort("cuff_wrench").Eval(ctx)
        np.testing.assert_allclose(cells(), shoe[[0, 1, 3, 4]]
                                   + cw[[9, 10, 18, 19]], atol=1e-9)
    assert np.abs(cells()).max() > 50.0
    none = make_station(load_scenario(None, ["duration=1"]))
    ctx2 = none.diagram.CreateDefaultContext()
    assert np.isnan(none.diagram.GetOutputPort("load_cell_left").Eval(ctx2)).all()
    # Without load cells the sampler leaves their state alone (no reading
    # per tick): NaN after the initialization and samples of a walk too.
    sim2 = Simulator(none.diagram)
    ctx2 = sim2.get_mutable_context()
    none.diagram.GetInputPort("motor_torque").FixValue(ctx2, np.zeros(4))
    none.set_initial_state(ctx2, 0.0)
    sim2.Initialize()
    sim2.AdvanceTo(0.3)
    for side in ("left", "right"):
        assert np.isnan(none.diagram.GetOutputPort(
            f"load_cell_{side}").Eval(ctx2)).all()
