"""The ExoMotus-X2 as a Drake model: SDFormat for simulation, link inertials.

Geometry (all joints turn about world -y, so positive angles swing a hanging
leg forward; docs/architecture.md, "Conventions and the model"):

* backpack frame: origin on the hip axis; CoM ``com_up`` above it and
  ``com_forward`` ahead of it (negative: behind).
* thigh frame at its hip, knee at (0, 0, -L_thigh); shank frame at its knee,
  ankle at (0, 0, -L_shank); foot frame at its ankle. The foot is the
  footplate the user's shoe is strapped onto: its underside ``ankle_height``
  below the ankle, with heel and toe contact spheres ``heel_back`` behind
  and ``toe_forward`` ahead (they touch the ground); its top face
  ``footplate_thickness`` higher (a box, the shoe's support).

Table II lists upper and lower thigh (and shank) separately; they are welded
into one body per link with the parallel-axis theorem (:func:`link_inertials`):

    m = m_u + m_l,  z_c = (m_u z_u + m_l z_l) / m,
    I = I_u + m_u (z_u - z_c)^2 + I_l + m_l (z_l - z_c)^2.

For the default thigh (z_u = -0.0811, z_l = -(0.39 - 0.05564) = -0.33436):
m = 2.84 kg, z_c = -0.27194 m, I = 0.002197 + 0.7 * 0.19084^2 + 0.005901
+ 2.14 * 0.06242^2 = 0.04193 kg m^2 (tests/test_model.py checks it).

The foot CoM lies ``foot.com_offset`` (0.08834 m) ahead of the ankle along
the sole. The controller's 5-link model (Appendix B) lumps the foot into the
shank in its neutral pose (sole perpendicular to the shank).
"""

from __future__ import annotations

import dataclasses as dc
import math
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser

from exo_drake.config.params import MODELS_DIR, ExoParams

SDF_FILE = MODELS_DIR / "x2.sdf"
PACKAGE_XML = MODELS_DIR / "package.xml"
SIDES = ("left", "right")
CONTACT_RADIUS = 0.01  # m, heel and toe contact spheres


@dc.dataclass(frozen=True)
class PlanarInertial:
    """Mass [kg], CoM (x forward, z up) in the link frame [m], inertia about
    the CoM and the sagittal axis [kg m^2]."""

    mass: float
    com_x: float
    com_z: float
    inertia: float


def combine(*parts: PlanarInertial) -> PlanarInertial:
    """Weld planar inertials with the parallel-axis theorem."""
    m = sum(p.mass for p in parts)
    cx = sum(p.mass * p.com_x for p in parts) / m
    cz = sum(p.mass * p.com_z for p in parts) / m
    inertia = sum(p.inertia + p.mass * ((p.com_x - cx) ** 2 + (p.com_z - cz) ** 2)
                  for p in parts)
    return PlanarInertial(m, cx, cz, inertia)


def link_inertials(params: ExoParams) -> dict[str, PlanarInertial]:
    """Inertials of backpack, thigh, shank, foot and the lumped shank+foot,
    each in its own link frame (see module docstring)."""
    i, g = params.inertials, params.geometry
    lt, ls = g.thigh_length, g.shank_length
    thigh = combine(
        PlanarInertial(i.upper_thigh.mass, 0.0, -i.upper_thigh.com_offset,
                       i.upper_thigh.inertia),
        PlanarInertial(i.lower_thigh.mass, 0.0, -(lt - i.lower_thigh.com_offset),
                       i.lower_thigh.inertia))
    shank = combine(
        PlanarInertial(i.upper_shank.mass, 0.0, -i.upper_shank.com_offset,
                       i.upper_shank.inertia),
        PlanarInertial(i.lower_shank.mass, 0.0, -(ls - i.lower_shank.com_offset),
                       i.lower_shank.inertia))
    foot = PlanarInertial(i.foot.mass, i.foot.com_offset, 0.0, i.foot.inertia)
    foot_in_shank = dc.replace(foot, com_z=foot.com_z - ls)
    return {
        "backpack": PlanarInertial(i.backpack.mass, i.backpack.com_forward,
                                   i.backpack.com_up, i.backpack.inertia),
        "thigh": thigh,
        "shank": shank,
        "foot": foot,
        "shank_foot": combine(shank, foot_in_shank),
    }


def _inertial_xml(p: PlanarInertial) -> str:
    # Only I_yy acts in the sagittal plane; I_xx = I_zz = I_yy keeps the 3D
    # tensor physical (triangle inequality) without inventing data.
    return (f"<inertial><pose>{p.com_x:.6g} 0 {p.com_z:.6g} 0 0 0</pose>"
            f"<mass>{p.mass:.6g}</mass><inertia><ixx>{p.inertia:.6g}</ixx>"
            f"<iyy>{p.inertia:.6g}</iyy><izz>{p.inertia:.6g}</izz><ixy>0</ixy>"
            f"<ixz>0</ixz><iyz>0</iyz></inertia></inertial>")


def _box_visual(name: str, length: float, width: float, x: float, z: float,
                rgba: str) -> str:
    return (f"<visual name='{name}'><pose>{x:.6g} 0 {z:.6g} 0 0 0</pose>"
            f"<geometry><box><size>{width} {width} {length:.6g}</size></box>"
            f"</geometry><material><diffuse>{rgba}</diffuse></material></visual>")


def exo_sdf_string(params: ExoParams, *, model_name: str = "x2",
                   actuated: bool = True) -> str:
    """SDFormat text of the exo for ``params`` (subject link lengths included).

    The backpack is free: the simulation station attaches it with a
    PlanarJoint. Hips and knees carry actuators (effort/velocity limits from
    ``params.limits``) unless ``actuated`` is False (the compliant drive of
    the station puts its actuators on separate rotor joints); ankles are
    passive (zero effort).
    """
    g, lim = params.geometry, params.limits
    inert = link_inertials(params)
    lt, ls = g.thigh_length, g.shank_length
    tau = lim.torque_max if actuated else 0.0
    vel = lim.velocity_peak
    plate_len = g.toe_forward + g.heel_back
    plate_x = (g.toe_forward - g.heel_back) / 2
    rad = math.radians
    out = ["<?xml version='1.0'?>",
           "<!-- Generated by exo_drake.dynamics.model.exo_sdf_string from "
           "models/x2_params.yaml; Table II inertias, docs/architecture.md geometry. -->",
           "<sdf version='1.9'>", f"<model name='{model_name}'>",
           "<link name='backpack'>", _inertial_xml(inert["backpack"]),
           _box_visual("backpack_visual", 0.5, 0.12, -0.10, 0.25,
                       "0.25 0.25 0.3 1"),
           f"<visual name='pelvis_bar'><pose>0 0 0 {rad(90):.6g} 0 0</pose>"
           f"<geometry><cylinder><radius>0.02</radius><length>{g.hip_width:.6g}"
           "</length></cylinder></geometry><material><diffuse>0.2 0.2 0.2 1"
           "</diffuse></material></visual>",
           "</link>"]
    for side, y in (("left", g.hip_width / 2), ("right", -g.hip_width / 2)):
        sole = -g.ankle_height + CONTACT_RADIUS
        out += [
            f"<link name='{side}_thigh'><pose relative_to='{side}_hip'/>",
            _inertial_xml(inert["thigh"]),
            _box_visual("visual", lt, 0.05, 0.0, -lt / 2, "0.6 0.6 0.65 1"),
            "</link>",
            f"<link name='{side}_shank'><pose relative_to='{side}_knee'/>",
            _inertial_xml(inert["shank"]),
            _box_visual("visual", ls, 0.045, 0.0, -ls / 2, "0.6 0.6 0.65 1"),
            "</link>",
            f"<link name='{side}_foot'><pose relative_to='{side}_ankle'/>",
            _inertial_xml(inert["foot"]),
            f"<visual name='sole'><pose>{plate_x:.6g} 0 "
            f"{-g.ankle_height + g.footplate_thickness / 2:.6g} 0 0 0</pose>"
            f"<geometry><box><size>{plate_len:.6g} 0.1 "
            f"{g.footplate_thickness:.6g}</size></box></geometry>"
            "<material><diffuse>0.15 0.15 0.15 1</diffuse></material></visual>",
            f"<collision name='plate'><pose>{plate_x:.6g} 0 "
            f"{-g.ankle_height + g.footplate_thickness / 2:.6g} 0 0 0</pose>"
            f"<geometry><box><size>{plate_len:.6g} 0.1 "
            f"{g.footplate_thickness:.6g}</size></box></geometry></collision>",
            f"<collision name='heel'><pose>{-g.heel_back:.6g} 0 {sole:.6g} 0 0 0"
            f"</pose><geometry><sphere><radius>{CONTACT_RADIUS}</radius></sphere>"
            "</geometry></collision>",
            f"<collision name='toe'><pose>{g.toe_forward:.6g} 0 {sole:.6g} 0 0 0"
            f"</pose><geometry><sphere><radius>{CONTACT_RADIUS}</radius></sphere>"
            "</geometry></collision>",
            "</link>",
            f"<joint name='{side}_hip' type='revolute'>"
            f"<pose relative_to='backpack'>0 {y:.6g} 0 0 0 0</pose>"
            f"<parent>backpack</parent><child>{side}_thigh</child>"
            "<axis><xyz>0 -1 0</xyz><limit>"
            f"<lower>{rad(lim.hip_min_deg):.10g}</lower>"
            f"<upper>{rad(lim.hip_max_deg):.10g}</upper>"
            f"<effort>{tau:g}</effort><velocity>{vel:g}</velocity>"
            "</limit></axis></joint>",
            f"<joint name='{side}_knee' type='revolute'>"
            f"<pose relative_to='{side}_thigh'>0 0 {-lt:.6g} 0 0 0</pose>"
            f"<parent>{side}_thigh</parent><child>{side}_shank</child>"
            "<axis><xyz>0 -1 0</xyz><limit>"
            f"<lower>{rad(lim.knee_min_deg):.10g}</lower>"
            f"<upper>{rad(lim.knee_max_deg):.10g}</upper>"
            f"<effort>{tau:g}</effort><velocity>{vel:g}</velocity>"
            "</limit></axis></joint>",
            f"<joint name='{side}_ankle' type='revolute'>"
            f"<pose relative_to='{side}_shank'>0 0 {-ls:.6g} 0 0 0</pose>"
            f"<parent>{side}_shank</parent><child>{side}_foot</child>"
            "<axis><xyz>0 -1 0</xyz><limit><lower>-0.7</lower><upper>0.7"
            "</upper><effort>0</effort></limit></axis></joint>",
        ]
    out += ["</model>", "</sdf>", ""]
    return "\n".join(out)


def add_exo(plant, params: ExoParams, *, name: str = "x2",
            actuated: bool = True):
    """Parse the exo for ``params`` into ``plant``; returns its model instance
    (``actuated``: see :func:`exo_sdf_string`)."""
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(PACKAGE_XML))
    (instance,) = parser.AddModelsFromString(
        exo_sdf_string(params, model_name=name, actuated=actuated), "sdf")
    return instance


def write_default_sdf(path: Path = SDF_FILE) -> Path:
    """Regenerate ``models/x2.sdf`` from the default parameters."""
    path.write_text(exo_sdf_string(ExoParams()))
    return path


def planar_com(inertial: PlanarInertial) -> np.ndarray:
    return np.array([inertial.com_x, inertial.com_z])
