"""Person-exo cuffs as LinearBushingRollPitchYaw force elements, and the
ground-truth interaction torque they produce.

Cuffs (scenario ``cuffs``; stiffness/damping from the literature, see
scenario.py): trunk brace (HAT <-> backpack), thigh cuff, shank cuff and foot
strap on each leg. Each bushing joins a frame A on the person's segment to a
frame C on the exo's link at the same place; person and exo frames coincide
when the joints are aligned, so the bushings are unstretched in every
aligned posture (the initial one included).

Ground truth (docs/architecture.md, "Simulation station ..."). Let W_c be
the spatial force cuff c applies to the exo at its exo frame origin C_c (the
force the *user applies to the exo*). With J_c the exo's spatial Jacobian of
C_c w.r.t. its flight velocities [x0, z0, θ0, LH, LK, RH, RK] (eq. 9; ankles
held, i.e. each foot moves with its shank as in Appendix B),

    τ_fly = Σ_c J_cᵀ W_c                                   (7)   tau_int_fly_true

* ``tau_int_joint_true`` (5) = τ_fly[2:7]: the backpack entry is the total
  moment of all cuff wrenches about the hip axis; each hip (knee) entry is
  the moment about that joint of the cuff wrenches on the links distal to
  it -- the torque the person's own joint feels, since the joints are
  aligned (signed as τ_int: user on exo, about -y).
* ``tau_int_true`` (5), in the controller's stance coordinates
  q = [θ0, LH, LK, RH, RK] (eq. 1): with the ``side`` ankle hinged to the
  ground, T_side = ∂q_fly/∂q = [-J_a,side; I5], J_a,side = ∂(ankle_side -
  hip)/∂q, and the stance foot's own strap left out (that foot is part of
  the ground in the stance model):

      τ_side = T_sideᵀ (τ_fly − J_strap,sideᵀ W_strap,side)
      tau_int_true = α τ_ls + (1 − α) τ_rs,   α = F_l,z / (F_l,z + F_r,z)

  with α of eq. (8) from the true vertical GRF (person + exo feet; 0.5
  when both are below 1 N). In single stance this is exactly the τ_int of
  eq. (1) the WECC estimator estimates; in double stance it is the
  α-blend of eqs. (5)-(7).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import (FixedOffsetFrame, JacobianWrtVariable,
                                    LinearBushingRollPitchYaw)
from pydrake.systems.framework import BasicVector, LeafSystem

CUFF_NAMES = ("trunk_brace", "left_thigh", "left_shank", "left_foot_strap",
              "right_thigh", "right_shank", "right_foot_strap")


@dc.dataclass
class CuffHandle:
    name: str
    bushing: LinearBushingRollPitchYaw
    person_frame: object
    exo_frame: object


def cuff_positions(cuffs, anthro) -> dict[str, tuple[str, np.ndarray]]:
    """Body and point (in the body frame) of each cuff; the same on the
    person's segment and on the exo's link."""
    out = {"trunk_brace": ("hat|backpack",
                           np.array([0.0, 0.0, cuffs.trunk_brace.position]))}
    for side in ("left", "right"):
        out[f"{side}_thigh"] = (f"{side}_thigh", np.array(
            [0.0, 0.0, -cuffs.thigh.position * anthro.thigh.length]))
        out[f"{side}_shank"] = (f"{side}_shank", np.array(
            [0.0, 0.0, -cuffs.shank.position * anthro.shank.length]))
        out[f"{side}_foot_strap"] = (f"{side}_foot", np.array(
            [cuffs.foot_strap.position, 0.0, -0.5 * anthro.ankle_height]))
    return out


def add_cuffs(plant, person, exo, cuffs, anthro) -> dict[str, CuffHandle]:
    """Add the seven bushings (before Finalize)."""
    handles = {}
    opts = {"trunk_brace": cuffs.trunk_brace, "thigh": cuffs.thigh,
            "shank": cuffs.shank, "foot_strap": cuffs.foot_strap}
    for name, (body, p) in cuff_positions(cuffs, anthro).items():
        if body == "hat|backpack":
            pb, eb = person.bodies["hat"], exo.bodies["backpack"]
            opt = opts["trunk_brace"]
        else:
            pb, eb = person.bodies[body], exo.bodies[body]
            opt = opts[name.split("_", 1)[1]]
        fa = plant.AddFrame(FixedOffsetFrame(f"cuff_{name}_person",
                                             pb.body_frame(), RigidTransform(p)))
        fc = plant.AddFrame(FixedOffsetFrame(f"cuff_{name}_exo",
                                             eb.body_frame(), RigidTransform(p)))
        kt, dt = opt.torsional_stiffness, opt.torsional_damping
        k, d = opt.stiffness, opt.damping
        b = plant.AddForceElement(LinearBushingRollPitchYaw(
            fa, fc, [kt, kt, kt], [dt, dt, dt], [k, k, k], [d, d, d]))
        handles[name] = CuffHandle(name, b, fa, fc)
    return handles


class CuffGroundTruth(LeafSystem):
    """Ground-truth interaction torques from the cuff bushings (module doc).

    Owns a private context of the (finalized) station plant.

    Input ports:
        plant_state (nq + nv), grf_true (4) [FLx, FLz, FRx, FRz].
    Output ports:
        tau_int_true (5), tau_int_joint_true (5), tau_int_fly_true (7),
        alpha_true (1),
        cuff_wrench (21): per cuff (CUFF_NAMES order) [Fx, Fz, My] the user
            applies to the exo at the exo cuff frame, world x/z force [N]
            and moment about -y [N m].
    """

    def __init__(self, plant, exo, handles: dict[str, CuffHandle], *,
                 flight_velocity_indices):
        super().__init__()
        self._plant = plant
        self._ctx = plant.CreateDefaultContext()
        self._h = [handles[n] for n in CUFF_NAMES]
        self._vi = np.asarray(flight_velocity_indices, int)
        self._ankle = {s: exo.bodies[f"{s}_foot"].body_frame()
                       for s in ("left", "right")}
        nx = plant.num_positions() + plant.num_velocities()
        self.DeclareVectorInputPort("plant_state", nx)
        self.DeclareVectorInputPort("grf_true", 4)
        self.DeclareVectorOutputPort("tau_int_true", 5, self._out("stance"))
        self.DeclareVectorOutputPort("tau_int_joint_true", 5,
                                     self._out("joint"))
        self.DeclareVectorOutputPort("tau_int_fly_true", 7, self._out("fly"))
        self.DeclareVectorOutputPort("alpha_true", 1, self._out("alpha"))
        self.DeclareVectorOutputPort("cuff_wrench", 21, self._out("wrench"))
        self._last_key = None
        self._last = None

    def _out(self, key):
        def calc(context, out: BasicVector):
            out.SetFromVector(self.compute(context)[key])
        return calc

    def compute(self, context) -> dict[str, np.ndarray]:
        """Memoised on (time, inputs): the five outputs share one solve."""
        x = self.get_input_port(0).Eval(context)
        grf = self.get_input_port(1).Eval(context)
        key = (context.get_time(), x.tobytes(), grf.tobytes())
        if key == self._last_key:
            return self._last
        self._last = self.evaluate(x, grf)
        self._last_key = key
        return self._last

    def evaluate(self, x: np.ndarray, grf: np.ndarray) -> dict[str, np.ndarray]:
        """Ground truth for a plant state and true GRF (see module doc)."""
        plant, ctx = self._plant, self._ctx
        plant.SetPositionsAndVelocities(ctx, x)
        world = plant.world_frame()
        gens, wrench = {}, np.zeros((7, 3))
        for i, h in enumerate(self._h):
            # F_C_C: moment about Co and force, expressed in C -> world.
            F = h.bushing.CalcBushingSpatialForceOnFrameC(ctx)
            R = h.exo_frame.CalcRotationMatrixInWorld(ctx).matrix()
            tau_w, f_w = R @ F.rotational(), R @ F.translational()
            J = plant.CalcJacobianSpatialVelocity(
                ctx, JacobianWrtVariable.kV, h.exo_frame, np.zeros(3),
                world, world)
            gens[h.name] = (J.T @ np.concatenate([tau_w, f_w]))[self._vi]
            wrench[i] = [f_w[0], f_w[2], -tau_w[1]]
        fly = sum(gens.values())
        stance = {}
        for side in ("left", "right"):
            g = fly - gens[f"{side}_foot_strap"]
            Ja = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, self._ankle[side], np.zeros(3),
                world, world)[[0, 2]][:, self._vi[2:]]
            stance[side] = g[2:] - Ja.T @ g[:2]
        fl, fr = max(grf[1], 0.0), max(grf[3], 0.0)
        alpha = fl / (fl + fr) if fl + fr > 1.0 else 0.5
        return {"fly": fly, "joint": fly[2:].copy(),
                "stance": alpha * stance["left"] + (1 - alpha) * stance["right"],
                "alpha": np.array([alpha]), "wrench": wrench.reshape(-1),
                "stance_left": stance["left"], "stance_right": stance["right"]}
