"""Drive units and sensor counts <-> the project's SI values and signs.

One implementation of each conversion (bridge ``decode_*``, simulated network
``encode_*``), CORC's formulas (docs/x2.md, "Facts carried over") with
``X2Config.conventions``: joint angle from CORC's two drive/joint pairs minus
q0, velocity in 0.1 count/s, torque in per mille of the rated torque,
gauges and plates (raw − offset) x scale, the backpack from the IMU's
quaternion and gyro. ``from_corc_*`` apply the same signs to values CORC
logs. The formulas: docs/architecture.md, "The X2 on its CAN bus".
"""

from __future__ import annotations

import math
import struct

import numpy as np

from exo_drake.hardware.x2.config import X2Config

INT16 = (-2 ** 15, 2 ** 15 - 1)
INT32 = (-2 ** 31, 2 ** 31 - 1)
IMU_FRAME = struct.Struct("<7f")   # qx qy qz qw wx wy wz, 28 bytes


def _slope_intercept(pairs) -> tuple[float, float]:
    a, b, ja, jb = (float(x) for x in pairs)
    slope = (b - a) / (math.radians(jb) - math.radians(ja))
    return slope, a - slope * math.radians(ja)


def _clip_round(x, lo_hi) -> np.ndarray:
    return np.clip(np.rint(x), *lo_hi).astype(np.int64)


class Units:
    """Conversions of one robot's config (module doc). Joint order LH, LK,
    RH, RK; arrays in, arrays out."""

    def __init__(self, config: X2Config) -> None:
        d, cv = config.drives, config.conventions
        hip, knee = _slope_intercept(d.hip_pairs), _slope_intercept(d.knee_pairs)
        self.slope = np.array([hip[0], knee[0], hip[0], knee[0]])
        self.intercept = np.array([hip[1], knee[1], hip[1], knee[1]])
        self.q0 = np.asarray(d.position_offset_rad, float)
        self.joint_sign = np.asarray(cv.joint_sign, float)
        self.torque_unit = d.motor_rated_torque * d.reduction_ratio / 1000.0
        self.torque_sign = np.sign(self.slope) * self.joint_sign
        self.velocity_per_count = float(d.velocity_per_count_s)
        g = config.gauges
        self.gauge_scale = np.asarray(g.scale, float) * np.asarray(
            cv.gauge_sign, float)
        self.grf_sign = np.asarray(cv.grf_sign, float)
        self.grf_scale = np.asarray(config.grf.scale, float) * self.grf_sign
        self.backpack_upright = float(cv.backpack_upright_rad)
        self.backpack_sign = float(cv.backpack_sign)
        self.backpack_rate_sign = float(cv.backpack_rate_sign)

    # -- drives ----------------------------------------------------------
    def decode_position(self, counts) -> np.ndarray:
        corc = (np.asarray(counts, float) - self.intercept) / self.slope
        return self.joint_sign * (corc - self.q0)

    def encode_position(self, q) -> np.ndarray:
        corc = np.asarray(q, float) / self.joint_sign + self.q0
        return _clip_round(self.slope * corc + self.intercept, INT32)

    def decode_velocity(self, units) -> np.ndarray:
        return self.joint_sign * np.asarray(units, float) / (
            self.slope * self.velocity_per_count)

    def encode_velocity(self, v) -> np.ndarray:
        return _clip_round(self.slope * self.velocity_per_count
                           * np.asarray(v, float) / self.joint_sign, INT32)

    def decode_torque(self, units) -> np.ndarray:
        return self.torque_sign * np.asarray(units, float) * self.torque_unit

    def encode_torque(self, tau) -> np.ndarray:
        return _clip_round(np.asarray(tau, float) / (self.torque_sign
                                                     * self.torque_unit), INT16)

    # -- force boards ----------------------------------------------------
    def decode_gauges(self, raw, offset) -> np.ndarray:
        return (np.asarray(raw, float) - np.asarray(offset, float)) \
            * self.gauge_scale

    def encode_gauges(self, tau, offset) -> np.ndarray:
        return _clip_round(np.asarray(tau, float) / self.gauge_scale
                           + np.asarray(offset, float), INT32)

    def decode_grf(self, raw, offset) -> np.ndarray:
        return (np.asarray(raw, float) - np.asarray(offset, float)) \
            * self.grf_scale

    def encode_grf(self, fz, offset) -> np.ndarray:
        return _clip_round(np.asarray(fz, float) / self.grf_scale
                           + np.asarray(offset, float), INT32)

    # -- CORC's own values (its logs) ------------------------------------
    def from_corc_joint(self, x) -> np.ndarray:
        """CORC's joint angles, rates or torques (rad, rad/s, Nm: its
        ``getPosition``/``getVelocity``/``setTorque`` values, homing offset
        included) in the project's signs."""
        return self.joint_sign * np.asarray(x, float)

    def from_corc_backpack(self, angle, rate=0.0):
        """(theta0, rate) of CORC's backpack angle (pi/2 upright) and rate
        (``getBackPackAngleOnMedianPlane`` and its rate)."""
        return (self.backpack_sign * (np.asarray(angle, float)
                                      - self.backpack_upright),
                self.backpack_rate_sign * np.asarray(rate, float))

    def from_corc_grf(self, x) -> np.ndarray:
        """CORC's ground reaction forces ((raw - offset) x scale) in the
        project's sign (load positive)."""
        return self.grf_sign * np.asarray(x, float)

    # -- backpack IMU ----------------------------------------------------
    def decode_backpack(self, quat_xyzw, gyro_xyz) -> tuple[float, float]:
        """(theta0, rate) from the IMU's quaternion and gyro (module doc)."""
        R = rotation_matrix(quat_xyzw)
        corc = math.pi / 2 - math.asin(min(1.0, max(-1.0, R[2, 2])))
        alpha = math.atan2(-R[0, 2], R[1, 2])
        ca, sa = math.cos(alpha), math.sin(alpha)
        R_AB = np.array([[0.0, ca, -sa], [0.0, sa, ca], [-1.0, 0.0, 0.0]])
        w = R_AB.T @ R @ np.asarray(gyro_xyz, float)
        theta0, rate = self.from_corc_backpack(corc, -w[1])
        return float(theta0), float(rate)

    def encode_backpack(self, theta0: float, rate: float) -> bytes:
        """The 28 bytes an IMU whose frame is turned about the joint axis by
        CORC's angle sends for this pitch and rate (the inverse of
        :meth:`decode_backpack`)."""
        corc = theta0 / self.backpack_sign + self.backpack_upright
        corc_rate = rate / self.backpack_rate_sign
        h = 0.5 * corc
        return IMU_FRAME.pack(math.sin(h), 0.0, 0.0, math.cos(h),
                              corc_rate, 0.0, 0.0)


def rotation_matrix(q_xyzw) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w), as Eigen's
    ``toRotationMatrix`` (no normalisation)."""
    x, y, z, w = (float(v) for v in q_xyzw)
    tx, ty, tz = 2 * x, 2 * y, 2 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    return np.array([[1 - (tyy + tzz), txy - twz, txz + twy],
                     [txy + twz, 1 - (txx + tzz), tyz - twx],
                     [txz - twy, tyz + twx, 1 - (txx + tyy)]])
