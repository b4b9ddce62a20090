"""What the Meshcat scene shows beyond the plant's illustration geometry.

:class:`SceneOverlay`, a LeafSystem publishing at the visualizer's period,
draws from the station's outputs the treadmill (stripes fixed, deck moving
with the person), an arrow per cuff (``cuff_wrench``, orange) and per foot
(``grf_true``, green), and a disc at each hip and knee coloured by
``tau_int_true`` (``TORQUE_BINS`` steps up to ±``torque_range`` Nm); all is
written into Meshcat's recording, so a saved HTML replays it.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import (Box, Cylinder, Meshcat, MeshcatCone, Rgba)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from exo_drake.dynamics.leaf_system import ExoLeafSystem
from exo_drake.station.cuffs import CUFF_NAMES

PREFIX = "/scene"
TORQUE_BINS = 9
CUFF_COLOR = Rgba(0.90, 0.62, 0.0, 0.9)     # orange
GRF_COLOR = Rgba(0.0, 0.62, 0.45, 0.9)      # bluish green
BELT_COLOR = Rgba(0.18, 0.18, 0.2, 1.0)
STRIPE_COLOR = Rgba(0.55, 0.55, 0.58, 1.0)
DECK_COLOR = Rgba(0.45, 0.47, 0.5, 1.0)
STRIPE_SPACING = 0.25   # m
BELT_WIDTH = 0.7        # m
DECK_LENGTH = 1.8       # m


def torque_colors(n: int = TORQUE_BINS) -> list[Rgba]:
    """``n`` colours from blue (#0072b2, −range) over light grey to
    vermillion (#d55e00, +range)."""
    neg, mid, pos = (np.array([0.0, 0.447, 0.698]), np.array([0.85, 0.85, 0.85]),
                     np.array([0.835, 0.369, 0.0]))
    out = []
    for k in range(n):
        s = 2.0 * k / (n - 1) - 1.0
        c = mid + (neg - mid) * -s if s < 0 else mid + (pos - mid) * s
        out.append(Rgba(*c, 1.0))
    return out


def torque_bin(tau: float, torque_range: float, n: int = TORQUE_BINS) -> int:
    """The colour bin of ``tau`` [Nm]: 0 at −range or below, n−1 at +range
    or above, the middle one around zero; a non-finite torque is the
    middle bin."""
    if not math.isfinite(tau):
        return n // 2
    s = min(max(tau / torque_range, -1.0), 1.0)
    return int(round((s + 1.0) * 0.5 * (n - 1)))


def arrow_pose(origin: np.ndarray, force: np.ndarray) -> RigidTransform:
    """The pose of an arrow frame at ``origin`` whose +z is along
    ``force`` (any direction for a zero force)."""
    n = float(np.linalg.norm(force))
    R = (RotationMatrix.MakeFromOneVector(force / n, 2) if n > 1e-9
         else RotationMatrix())
    return RigidTransform(R, origin)


class SceneOverlay(ExoLeafSystem):
    """Treadmill, cuff and ground force arrows, interaction-torque discs in
    ``meshcat`` (module doc). Inputs ``plant_state``, ``cuff_wrench`` (21),
    ``grf_true`` (4), ``tau_int_true`` (5): the station's ports of those
    names. ``station``: the built :class:`~exo_drake.station.station.
    Station` (its plant, exo joints, cuff frames, the scenario's speed and
    duration).

    .. pydrake_system::

        name: SceneOverlay
        input_ports:
        - plant_state
        - cuff_wrench
        - grf_true
        - tau_int_true
    """

    def __init__(self, station, meshcat: Meshcat, *, publish_period: float,
                 force_scale: float = 0.002, torque_range: float = 30.0):
        super().__init__()
        if not (publish_period > 0 and force_scale > 0 and torque_range > 0):
            raise ValueError("SceneOverlay: publish_period, force_scale and "
                             "torque_range must be > 0")
        self._meshcat = meshcat
        self._plant = station.plant
        self._pctx = self._plant.CreateDefaultContext()
        self._scale = float(force_scale)
        self._range = float(torque_range)
        self._speed = float(station.scenario.speed)
        self._cuffs = [station.cuffs[n].exo_frame for n in CUFF_NAMES]
        ex = station.exo
        self._joints = [ex.joints[j].frame_on_child() for j in
                        ("left_hip", "left_knee", "right_hip", "right_knee")]
        self._feet = [ex.bodies["left_foot"].body_frame(),
                      ex.bodies["right_foot"].body_frame()]
        self._bins = [-1] * 4
        nx = self._plant.num_multibody_states()
        self.DeclareVectorInputPort("plant_state", nx)
        self.DeclareVectorInputPort("cuff_wrench", 3 * len(CUFF_NAMES))
        self.DeclareVectorInputPort("grf_true", 4)
        self.DeclareVectorInputPort("tau_int_true", 5)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._draw)
        self.DeclareForcedPublishEvent(self._draw)
        self._setup(float(station.scenario.duration))

    # -- the static scene ----------------------------------------------------
    def _arrow(self, path: str, rgba: Rgba, radius: float) -> None:
        m = self._meshcat
        m.SetObject(f"{path}/shaft/body", Cylinder(radius, 1.0), rgba)
        m.SetTransform(f"{path}/shaft/body", RigidTransform([0, 0, 0.5]))
        m.SetObject(f"{path}/head/cone", MeshcatCone(0.04, 2 * radius,
                                                     2 * radius), rgba)
        m.SetTransform(f"{path}/head/cone",
                       RigidTransform(RotationMatrix.MakeXRotation(math.pi)))

    def _setup(self, duration: float) -> None:
        m = self._meshcat
        m.Delete(PREFIX)
        length = self._speed * duration + DECK_LENGTH + 1.0
        x0 = -0.5 * DECK_LENGTH
        m.SetObject(f"{PREFIX}/belt", Box(length, BELT_WIDTH, 0.01), BELT_COLOR)
        m.SetTransform(f"{PREFIX}/belt",
                       RigidTransform([x0 + 0.5 * length, 0.0, -0.0052]))
        for k in range(int(length / STRIPE_SPACING)):
            p = f"{PREFIX}/stripes/{k}"
            m.SetObject(p, Box(0.02, BELT_WIDTH, 0.001), STRIPE_COLOR)
            m.SetTransform(p, RigidTransform([x0 + k * STRIPE_SPACING, 0, 0]))
        deck = f"{PREFIX}/treadmill"
        for side, y in (("left", 0.5 * BELT_WIDTH + 0.05),
                        ("right", -0.5 * BELT_WIDTH - 0.05)):
            m.SetObject(f"{deck}/{side}_deck", Box(DECK_LENGTH, 0.1, 0.06),
                        DECK_COLOR)
            m.SetTransform(f"{deck}/{side}_deck", RigidTransform([0, y, 0.0]))
            m.SetObject(f"{deck}/{side}_rail", Box(0.9, 0.03, 0.03), DECK_COLOR)
            m.SetTransform(f"{deck}/{side}_rail",
                           RigidTransform([0.25, y, 1.0]))
            for x in (-0.2, 0.7):
                m.SetObject(f"{deck}/{side}_post{x:g}", Box(0.03, 0.03, 1.0),
                            DECK_COLOR)
                m.SetTransform(f"{deck}/{side}_post{x:g}",
                               RigidTransform([x, y, 0.5]))
        for n in CUFF_NAMES:
            self._arrow(f"{PREFIX}/cuff_force/{n}", CUFF_COLOR, 0.008)
        for s in ("left", "right"):
            self._arrow(f"{PREFIX}/ground_force/{s}", GRF_COLOR, 0.012)
        colors = torque_colors()
        for j in range(4):
            for k, c in enumerate(colors):
                p = f"{PREFIX}/torque/{j}/{k}"
                m.SetObject(p, Cylinder(0.045, 0.02), c)
                # the disc's axis along world y, the joints' axis
                m.SetTransform(p, RigidTransform(
                    RotationMatrix.MakeXRotation(math.pi / 2), [0, 0.13, 0]))
                m.SetProperty(p, "visible", False)

    # -- every publish ---------------------------------------------------------
    def _set_arrow(self, path: str, origin: np.ndarray, force: np.ndarray,
                   t: float) -> None:
        m = self._meshcat
        L = max(float(np.linalg.norm(force)) * self._scale, 1e-4)
        m.SetTransform(path, arrow_pose(origin, force), t)
        m.SetProperty(f"{path}/shaft", "scale", [1.0, 1.0, L], t)
        m.SetTransform(f"{path}/head", RigidTransform([0, 0, L]), t)

    def _draw(self, context) -> None:
        t = context.get_time()
        x = self.get_input_port(0).Eval(context)
        w = self.get_input_port(1).Eval(context)
        grf = self.get_input_port(2).Eval(context)
        tau = self.get_input_port(3).Eval(context)
        if not np.all(np.isfinite(x)):
            return
        plant, pc = self._plant, self._pctx
        plant.SetPositionsAndVelocities(pc, x)
        m = self._meshcat
        m.SetTransform(f"{PREFIX}/treadmill",
                       RigidTransform([self._speed * t, 0, 0]), t)
        for n, frame, k in zip(CUFF_NAMES, self._cuffs, range(len(CUFF_NAMES))):
            p = frame.CalcPoseInWorld(pc).translation()
            f = np.array([w[3 * k], 0.0, w[3 * k + 1]])
            self._set_arrow(f"{PREFIX}/cuff_force/{n}", p, f, t)
        for s, frame, k in zip(("left", "right"), self._feet, (0, 2)):
            p = frame.CalcPoseInWorld(pc).translation().copy()
            p[2] = 0.0
            self._set_arrow(f"{PREFIX}/ground_force/{s}", p,
                            np.array([grf[k], 0.0, grf[k + 1]]), t)
        for j, frame in enumerate(self._joints):
            m.SetTransform(f"{PREFIX}/torque/{j}",
                           RigidTransform(frame.CalcPoseInWorld(pc).translation()),
                           t)
            b = torque_bin(float(tau[1 + j]), self._range)
            if b != self._bins[j]:
                if self._bins[j] >= 0:
                    m.SetProperty(f"{PREFIX}/torque/{j}/{self._bins[j]}",
                                  "visible", False, t)
                m.SetProperty(f"{PREFIX}/torque/{j}/{b}", "visible", True, t)
                self._bins[j] = b


def add_scene_overlay(builder: DiagramBuilder, station, meshcat: Meshcat, *,
                      publish_period: float) -> SceneOverlay:
    """A :class:`SceneOverlay` in ``builder``, wired to the station
    Diagram's ports."""
    overlay = builder.AddNamedSystem("scene_overlay", SceneOverlay(
        station, meshcat, publish_period=publish_period))
    sd = station.diagram
    for name in ("plant_state", "cuff_wrench", "grf_true", "tau_int_true"):
        builder.Connect(sd.GetOutputPort(name), overlay.GetInputPort(name))
    return overlay
