"""Person-exo cuffs as ``LinearBushingRollPitchYaw`` force elements, and the
ground-truth interaction torque they produce.

Trunk brace, thigh and shank cuffs and foot strap per leg (scenario
``cuffs``), unstretched in every aligned posture. With W_c the wrench cuff
c applies to the exo and J_c the exo's Jacobian of its frame in flight
coordinates (eq. 9)::

    τ_fly = Σ_c J_cᵀ W_c                          tau_int_fly_true (7)
    tau_int_joint_true = τ_fly[2:7]               felt at the joints (5)
    τ_side = T_sideᵀ (τ_fly − J_foot,sideᵀ w_side (W_strap + W_shoe)_side)
    tau_int_true = α τ_ls + (1 − α) τ_rs          eq. (8) α from the true GRF

A grounded foot's wrenches are weighted out by :func:`airborne`. In single
stance this is eq. (1)'s τ_int; in double stance the α-blend of eqs. (5)-(7).
The derivation: docs/architecture.md, "Simulation station, ...".
"""

from __future__ import annotations

import dataclasses as dc
import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import (FixedOffsetFrame, JacobianWrtVariable,
                                    LinearBushingRollPitchYaw)

from exo_drake.station.truth_kernels import (TRUTH_SIZE, _airborne_core,
                                             _alpha_core, _packed_kernel,
                                             _truth_kernel)
from exo_drake.station.exo_plant import exo_index_map
from exo_drake.station.person import person_coordinate_map

CUFF_NAMES = ("trunk_brace", "left_thigh", "left_shank", "left_foot_strap",
              "right_thigh", "right_shank", "right_foot_strap")
def airborne(grf: np.ndarray) -> np.ndarray:
    """Per side [left, right] the weight, 1 (plate off the ground) to 0 (on
    it), of the foot's human wrenches in the interaction (module doc)."""
    return np.array(_airborne_core.py_func(float(grf[1]), float(grf[3])))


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


class CuffGroundTruth:
    """Ground-truth interaction torques from the cuff bushings (module doc).

    Owns a private context of the (finalized) station plant. The station's
    sensor sampler (sensors.SensorSampler) evaluates it at every sample,
    on the state its sensors read, and holds :meth:`packed` as its
    ``truth`` output, which the station splits into the ``TRUTH_PORTS``:
    tau_int_true (5), tau_int_joint_true (5), tau_int_fly_true (7),
    alpha_true (1), cuff_wrench (21: per cuff, CUFF_NAMES order, [Fx, Fz,
    My] the user applies to the exo at the exo cuff frame, world x/z force
    [N] and moment about -y [N m]), grf_true (4: [FLx, FLz, FRx, FRz]),
    shoe_wrench (6: per side [Fx, Fz, My about the world origin] the shoe
    applies to the footplate).

    Speed: one numba kernel, no Drake call (:meth:`evaluate`). The person's
    and the exo's planar chains give each cuff's two frames, their
    velocities and angles, from the joint offsets read off the finalized
    plant; the bushing wrench is Drake's LinearBushingRollPitchYaw law in
    the plane (:func:`_bushing`); the projection J_cᵀ W_c is the chain's
    moment-arm form of the same Jacobians. :meth:`evaluate_reference` is
    the straightforward form -- Drake's bushing wrenches, frame rotations
    and Jacobians -- kept as the test reference (equal to 1e-9). (Seven
    Drake bushing calls alone cost ~50 µs of the tick, binding overhead.)
    """

    size = TRUTH_SIZE

    def __init__(self, plant, exo, person, handles: dict[str, CuffHandle],
                 *, flight_velocity_indices):
        self._plant = plant
        self._ctx = plant.CreateDefaultContext()
        self._h = [handles[n] for n in CUFF_NAMES]
        self._vi = np.asarray(flight_velocity_indices, int)
        self._ankle = {s: exo.bodies[f"{s}_foot"].body_frame()
                       for s in ("left", "right")}
        eq, _, aq, av = exo_index_map(plant, exo)
        nq = plant.num_positions()
        pq, pv = person_coordinate_map(plant, person)
        # One gather of the state: exo flight q (7), its v (7), ankle q (2)
        # and v (2), the person's q (9) and v (9) (PERSON_COORDS order).
        self._gather = np.concatenate([eq, nq + self._vi, aq, nq + av, pq,
                                       nq + pv]).astype(int)
        self._kernel = _truth_kernel.entry()
        self._packed = _packed_kernel.entry()
        self._init_chain(exo, person)

    def packed(self, x: np.ndarray, grf: np.ndarray,
               shoe: np.ndarray) -> np.ndarray:
        """The ``truth`` output for a plant state, the true GRF and the
        shoes' wrenches (:meth:`evaluate`), in ``TRUTH_PORTS`` order."""
        return self._packed(x, grf, shoe, *self.constants())

    def constants(self) -> tuple:
        """The packed truth's constants after (x, grf, shoe), as
        ``truth_kernels.packed_truth_core`` takes them: the state's gather,
        the cuffs' side, level and point, the exo's and the person's joint
        offsets, the bushings' gains."""
        return (self._gather, self._k_side, self._k_level, self._k_point,
                self._k_joint_off, self._k_person_off, self._k_gains)

    def _init_chain(self, exo, person) -> None:
        """Planar chain data: joint offsets (x, z) in the parent body frame,
        of the exo and of the person, each cuff's link (level 0 backpack /
        HAT, 1 thigh, 2 shank, 3 foot) and point (x, z) in that link's
        frame (the same on both), and its bushing constants."""
        def xz(frame):
            X = frame.GetFixedPoseInBodyFrame()
            if not np.allclose(X.rotation().matrix(), np.eye(3), atol=1e-12):
                raise ValueError(f"{frame.name()}: rotated joint/cuff frame; "
                                 "the planar ground truth needs none")
            p = X.translation()
            return (float(p[0]), float(p[2]))

        def offsets(joints, who):
            out = []
            for s in ("left", "right"):
                for j in ("hip", "knee", "ankle"):
                    joint = joints[f"{s}_{j}"]
                    if xz(joint.frame_on_child()) != (0.0, 0.0):
                        raise ValueError(f"{who} {s}_{j}: child frame off "
                                         "the body origin")
                    if not np.allclose(joint.revolute_axis(), [0, -1, 0]):
                        raise ValueError(f"{who} {s}_{j}: the planar ground "
                                         "truth needs joints about -y")
                    out.append(xz(joint.frame_on_parent()))
            return np.array(out)
        self._k_joint_off = offsets(exo.joints, "exo")
        self._k_person_off = offsets(person.joints, "person")
        for name, axis in (("pelvis_x", [1, 0, 0]), ("pelvis_z", [0, 0, 1])):
            j = person.joints[name]
            if not np.allclose(j.translation_axis(), axis):
                raise ValueError(f"person {name}: axis {j.translation_axis()}, "
                                 f"the planar ground truth needs {axis}")
        if not np.allclose(person.joints["trunk_pitch"].revolute_axis(),
                           [0, -1, 0]):
            raise ValueError("person trunk_pitch: the planar ground truth "
                             "needs a joint about -y")
        body_level = {"backpack": (None, 0), "hat": (None, 0)}
        for s in ("left", "right"):
            for lvl, part in ((1, "thigh"), (2, "shank"), (3, "foot")):
                body_level[exo.bodies[f"{s}_{part}"].name()] = (s, lvl)
        self._cuff_link = []
        gains = []
        for h in self._h:
            side, lvl = body_level[h.exo_frame.body().name()]
            if (body_level[h.person_frame.body().name()] != (side, lvl)
                    or xz(h.person_frame) != xz(h.exo_frame)):
                raise ValueError(f"{h.name}: person and exo cuff frames not "
                                 "at the same place of the same segment")
            self._cuff_link.append((side, lvl, xz(h.exo_frame)))
            b = h.bushing
            k, d = b.force_stiffness_constants(), b.force_damping_constants()
            if k[0] != k[2] or d[0] != d[2]:
                raise ValueError(f"{h.name}: the planar bushing law needs "
                                 "equal x and z force constants")
            gains.append([k[0], d[0], b.torque_stiffness_constants()[1],
                          b.torque_damping_constants()[1]])
        self._k_gains = np.array(gains)
        # The same as arrays for the kernel (side -1 = backpack, 0, 1).
        self._k_side = np.array([-1 if s is None else ("left", "right").index(s)
                                 for s, _, _ in self._cuff_link], np.int64)
        self._k_level = np.array([lvl for _, lvl, _ in self._cuff_link],
                                 np.int64)
        self._k_point = np.array([p for _, _, p in self._cuff_link])
        x0 = np.zeros(self._plant.num_positions()
                      + self._plant.num_velocities())
        self.evaluate(x0, np.zeros(4))   # compile / load now, not in a run
        self.packed(x0, np.zeros(4), np.zeros(6))

    @staticmethod
    def _alpha(grf) -> float:
        return _alpha_core.py_func(float(grf[1]), float(grf[3]))

    def evaluate(self, x: np.ndarray, grf: np.ndarray,
                 shoe: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Ground truth for a plant state, the true GRF and the shoes'
        wrenches on the footplates (None: none; see module doc).

        Planar form of τ_c = J_cᵀ W_c: with W_c = (f, m) at the cuff point
        P (world x/z force, moment about -y), the x0/z0 entries are f and
        every rotational entry whose joint O is proximal to the cuff is
        m + (P − O) × f (× = moment about -y); likewise Jₐᵀ g = (A − O) × g.
        """
        fly, st_l, st_r, wrench = self._truth_terms(x, grf, shoe)
        alpha = self._alpha(grf)
        return {"fly": fly, "joint": fly[2:].copy(),
                "stance": alpha * st_l + (1 - alpha) * st_r,
                "alpha": np.array([alpha]), "wrench": wrench,
                "stance_left": st_l, "stance_right": st_r}

    def _truth_terms(self, x, grf, shoe):
        """(fly, stance_left, stance_right, wrench) of :func:`_truth_core`
        for a plant state (:meth:`evaluate`)."""
        g = np.asarray(x, float)[self._gather]
        shoe = np.zeros(6) if shoe is None else np.asarray(shoe, float)
        return self._kernel(g, shoe, airborne(grf), self._k_side,
                            self._k_level, self._k_point, self._k_joint_off,
                            self._k_person_off, self._k_gains)

    def evaluate_reference(self, x: np.ndarray, grf: np.ndarray,
                           shoe: np.ndarray | None = None
                           ) -> dict[str, np.ndarray]:
        """:meth:`evaluate` with Drake's frame rotations and Jacobians (the
        straightforward form, J_cᵀ W_c per cuff and shoe; the test
        reference)."""
        plant, ctx = self._plant, self._ctx
        plant.SetPositionsAndVelocities(ctx, x)
        shoe = np.zeros(6) if shoe is None else np.asarray(shoe, float)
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
        air = airborne(grf)
        for k, side in enumerate(("left", "right")):
            gens[f"{side}_foot_strap"] = air[k] * gens[f"{side}_foot_strap"]
            # The shoe's wrench acts at the world origin (its moment is
            # about it), taken as a point of the footplate.
            foot = self._ankle[side]
            p_F = foot.CalcPoseInWorld(ctx).inverse().translation()
            J = plant.CalcJacobianSpatialVelocity(
                ctx, JacobianWrtVariable.kV, foot, p_F, world, world)
            fx, fz, m = shoe[3 * k:3 * k + 3]
            W = np.array([0.0, -m, 0.0, fx, 0.0, fz])
            gens[f"{side}_shoe"] = air[k] * (J.T @ W)[self._vi]
        fly = sum(gens.values())
        stance = {}
        for side in ("left", "right"):
            g = fly - gens[f"{side}_foot_strap"] - gens[f"{side}_shoe"]
            Ja = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, self._ankle[side], np.zeros(3),
                world, world)[[0, 2]][:, self._vi[2:]]
            stance[side] = g[2:] - Ja.T @ g[:2]
        alpha = self._alpha(grf)
        return {"fly": fly, "joint": fly[2:].copy(),
                "stance": alpha * stance["left"] + (1 - alpha) * stance["right"],
                "alpha": np.array([alpha]), "wrench": wrench.reshape(-1),
                "stance_left": stance["left"], "stance_right": stance["right"]}
