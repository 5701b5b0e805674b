"""Fossen/NED <-> MuJoCo conversion: the only module that knows MuJoCo's world is z-up.

MuJoCo world: x north, y west, z up (the water surface is z = 0, the pool floor z = -depth).
MuJoCo body:  x forward, y port, z up.
Fossen earth frame NED: x north, y east, z down.  Fossen body frame: x forward, y starboard, z down.

Both pairs differ by the same proper rotation S = diag(1, -1, -1) (180 degrees about x), so a
vector converts as v_ned = S v_mj in the earth frame and in the body frame alike, and a rotation
matrix as R_ned = S R_mj S.  Depth z_ned = -z_mj.

Free joint layout in MuJoCo: qpos = [p_world(3), quat_wxyz(4)], qvel = [v_world(3), omega_body(3)]
(translational velocity in the world frame, angular velocity in the body frame).
"""

from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.kinematics import rotation

S = np.diag([1.0, -1.0, -1.0])
"""The 180-degree rotation about x between MuJoCo's z-up frames and Fossen's z-down frames."""


def vec_to_ned(v_mj: np.ndarray) -> np.ndarray:
    """A 3-vector (or (..., 3) array) from a MuJoCo frame to the matching Fossen frame."""
    v = np.asarray(v_mj, dtype=float)
    return v * np.array([1.0, -1.0, -1.0])


vec_to_mj = vec_to_ned  # S is its own inverse


def quat_to_rotmat(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix (body -> world) of a unit quaternion [w, x, y, z]."""
    w, x, y, z = np.asarray(q_wxyz, dtype=float) / np.linalg.norm(q_wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotmat_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] (w >= 0) of a rotation matrix."""
    r = np.asarray(r, dtype=float)
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = np.empty(4)
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def rotation_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """R(eta) of Eq. 2 (corrected), body -> NED; see :func:`ucat_twin.core.kinematics.rotation`."""
    return rotation(phi, theta, psi)


def euler_from_rotation(r_ned: np.ndarray) -> np.ndarray:
    """[phi, theta, psi] (zyx) of a body -> NED rotation matrix; psi, phi in (-pi, pi]."""
    r = np.asarray(r_ned, dtype=float)
    theta = -np.arcsin(np.clip(r[2, 0], -1.0, 1.0))
    phi = np.arctan2(r[2, 1], r[2, 2])
    psi = np.arctan2(r[1, 0], r[0, 0])
    return np.array([phi, theta, psi])


def pose_to_mj(eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """eta = [x, y, z, phi, theta, psi] (NED) -> (MuJoCo world position, quaternion wxyz)."""
    eta = np.asarray(eta, dtype=float)
    pos = vec_to_mj(eta[:3])
    r_mj = S @ rotation_ned(*eta[3:6]) @ S
    return pos, rotmat_to_quat(r_mj)


def pose_to_ned(pos_mj: np.ndarray, quat_mj: np.ndarray) -> np.ndarray:
    """(MuJoCo world position, quaternion wxyz) -> eta = [x, y, z, phi, theta, psi] (NED)."""
    r_ned = S @ quat_to_rotmat(quat_mj) @ S
    return np.concatenate([vec_to_ned(pos_mj), euler_from_rotation(r_ned)])




def body_wrench_to_mj_world(wrench_body_ned: np.ndarray, quat_mj: np.ndarray) -> np.ndarray:
    """A body-frame wrench [X, Y, Z, K, M, N] (Fossen) -> [force, torque] in MuJoCo's world frame,
    the layout of ``MjData.xfrc_applied`` (applied at the body's centre of mass)."""
    w = np.asarray(wrench_body_ned, dtype=float)
    r_mj = quat_to_rotmat(quat_mj)
    return np.concatenate([r_mj @ vec_to_mj(w[:3]), r_mj @ vec_to_mj(w[3:6])])



def world_ned_to_mj(v_ned: np.ndarray) -> np.ndarray:
    """An earth-frame (NED) vector, e.g. a water current, -> MuJoCo world vector."""
    return vec_to_mj(v_ned)


def _rotmat9(qw: float, qx: float, qy: float, qz: float) -> tuple[float, ...]:
    """Body -> world rotation of a quaternion [w, x, y, z] (normalised here) as 9 floats,
    row-major, with scalar arithmetic (the twin needs it every control tick)."""
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw, qx, qy, qz = qw / n, qx / n, qy / n, qz / n
    return (
        1 - 2 * (qy * qy + qz * qz),
        2 * (qx * qy - qw * qz),
        2 * (qx * qz + qw * qy),
        2 * (qx * qy + qw * qz),
        1 - 2 * (qx * qx + qz * qz),
        2 * (qy * qz - qw * qx),
        2 * (qx * qz - qw * qy),
        2 * (qy * qz + qw * qx),
        1 - 2 * (qx * qx + qy * qy),
    )


def body_state_to_ned(pos_mj, quat_mj, v_body_mj, w_body_mj) -> tuple[np.ndarray, np.ndarray, tuple[float, ...]]:
    """World position and orientation (quaternion wxyz) and *body-frame* linear and angular
    velocity, all in MuJoCo's frames -> (eta, nu, R_mj as 9 floats, row-major), with scalar
    arithmetic (the twin calls it every control tick; its translational dofs are body-frame).
    Arguments: NumPy arrays or sequences of floats (3, 4, 3, 3 values)."""
    x, y, z = (float(v) for v in pos_mj) if isinstance(pos_mj, np.ndarray) else pos_mj
    qw, qx, qy, qz = quat_mj.tolist() if isinstance(quat_mj, np.ndarray) else quat_mj
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotmat9(qw, qx, qy, qz)
    bu, bv, bw = v_body_mj.tolist() if isinstance(v_body_mj, np.ndarray) else v_body_mj
    wx, wy, wz = w_body_mj.tolist() if isinstance(w_body_mj, np.ndarray) else w_body_mj
    eta = np.array([x, -y, -z, math.atan2(r21, r22), math.asin(max(-1.0, min(1.0, r20))), math.atan2(-r10, r00)])
    nu = np.array([bu, -bv, -bw, wx, -wy, -wz])
    return eta, nu, (r00, r01, r02, r10, r11, r12, r20, r21, r22)


def body_wrench_to_mj_world_r9(wrench_body_ned, r_mj9) -> tuple[float, ...]:
    """:func:`body_wrench_to_mj_world` with the body's MuJoCo rotation given as 9 floats
    (row-major, as :func:`body_state_to_ned` returns it) and plain floats in and out (per tick)."""
    X, Y, Z, K, M, N = wrench_body_ned
    Y, Z, M, N = -Y, -Z, -M, -N  # S: Fossen body -> MuJoCo body
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r_mj9
    return (
        r00 * X + r01 * Y + r02 * Z,
        r10 * X + r11 * Y + r12 * Z,
        r20 * X + r21 * Y + r22 * Z,
        r00 * K + r01 * M + r02 * N,
        r10 * K + r11 * M + r12 * N,
        r20 * K + r21 * M + r22 * N,
    )


def world_ned_to_body_ned_r9(v_ned, r_mj9) -> tuple[float, float, float]:
    """An earth-frame (NED) vector in the Fossen body frame, R_ned^T v = S R_mj^T S v, with the
    body's MuJoCo rotation as 9 floats (per tick: the water current seen from the body)."""
    x, y, z = v_ned
    y, z = -y, -z
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r_mj9
    return (r00 * x + r10 * y + r20 * z, -(r01 * x + r11 * y + r21 * z), -(r02 * x + r12 * y + r22 * z))
