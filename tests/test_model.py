"""The X2 model file, its package, and the welded link inertials."""

import numpy as np
import pytest
from pydrake.multibody.parsing import PackageMap
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RotationalInertia, SpatialInertia

from exo_drake.dynamics.model import (PACKAGE_XML, SDF_FILE, add_exo, combine,
                                      PlanarInertial, exo_sdf_string,
                                      link_inertials)


def test_committed_sdf_is_generated_from_defaults(params):
    # models/x2.sdf must be what exo_sdf_string makes of the default YAML.
    assert SDF_FILE.read_text() == exo_sdf_string(params)


def test_package_xml_resolves_through_package_map():
    pm = PackageMap()
    pm.AddPackageXml(str(PACKAGE_XML))
    assert pm.GetPath("exo_drake") == str(PACKAGE_XML.parent)


def test_thigh_parallel_axis_arithmetic(params):
    # dynamics/model.py docstring: 2.84 kg, CoM 0.27194 m below the hip, 0.04193 kg m^2.
    t = link_inertials(params)["thigh"]
    assert t.mass == pytest.approx(2.84)
    assert t.com_z == pytest.approx(-(0.7 * 0.0811 + 2.14 * 0.33436) / 2.84)
    zc = t.com_z
    by_hand = (0.002197 + 0.7 * (-0.0811 - zc) ** 2
               + 0.005901 + 2.14 * (-0.33436 - zc) ** 2)
    assert t.inertia == pytest.approx(by_hand, rel=1e-12)
    assert t.inertia == pytest.approx(0.04193, abs=1e-5)


def test_combine_matches_drake_spatial_inertia():
    a = PlanarInertial(1.5, 0.1, -0.2, 0.01)
    b = PlanarInertial(0.5, -0.05, 0.3, 0.02)
    c = combine(a, b)

    def sp(p):
        return SpatialInertia.MakeFromCentralInertia(
            p.mass, [p.com_x, 0, p.com_z],
            RotationalInertia(p.inertia, p.inertia, p.inertia))
    s = sp(a)
    s += sp(b)
    central = s.Shift(s.get_com()).CalcRotationalInertia()
    assert central.get_moments()[1] == pytest.approx(c.inertia, rel=1e-12)


def test_plant_has_actuated_hips_and_knees_passive_ankles(params):
    plant = MultibodyPlant(0.001)
    add_exo(plant, params)
    plant.Finalize()
    names = [plant.get_joint_actuator(i).name()
             for i in plant.GetJointActuatorIndices()]
    assert names == ["left_hip", "left_knee", "right_hip", "right_knee"]
    for i in plant.GetJointActuatorIndices():
        assert plant.get_joint_actuator(i).effort_limit() == 80.0
    knee = plant.GetJointByName("left_knee")
    assert knee.position_lower_limits()[0] == pytest.approx(np.deg2rad(-120))
    assert knee.position_upper_limits()[0] == pytest.approx(0.0)
    hip = plant.GetJointByName("right_hip")
    assert hip.position_upper_limits()[0] == pytest.approx(np.deg2rad(120))
    # Total mass 20.7 kg (Table II, both legs).
    m = sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(
        plant.GetModelInstanceByName("x2")))
    assert m == pytest.approx(20.7)


def test_positive_hip_swings_leg_forward(params):
    # The sign convention of docs/architecture.md checked by hand: hip +90 deg puts the knee
    # 0.39 m ahead of the hip at hip height.
    plant = MultibodyPlant(0.0)
    add_exo(plant, params)
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    plant.GetJointByName("left_hip").set_angle(ctx, np.pi / 2)
    knee = plant.GetFrameByName("left_shank")
    back = plant.GetFrameByName("backpack")
    p = plant.CalcRelativeTransform(ctx, back, knee).translation()
    assert p[0] == pytest.approx(0.39) and p[2] == pytest.approx(0.0, abs=1e-12)


def test_subject_lengths_reach_the_model(params):
    sdf = exo_sdf_string(params.with_link_lengths(thigh=0.45, shank=0.42))
    assert "0 0 -0.45 0 0 0" in sdf and "0 0 -0.42 0 0 0" in sdf
