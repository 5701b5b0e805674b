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

from ucat_twin.core.jit import njit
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


@njit(inline="always")
def rotmat9_nb(qw: float, qx: float, qy: float, qz: float):
    """Body -> world rotation of a quaternion [w, x, y, z] (normalised here) as 9 floats,
    row-major, with scalar arithmetic (compiled; the twin's kernels call it every control tick)."""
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


def _rotmat9(qw: float, qx: float, qy: float, qz: float) -> tuple[float, ...]:
    """:func:`rotmat9_nb` from Python (9 floats, row-major)."""
    return tuple(float(v) for v in rotmat9_nb(float(qw), float(qx), float(qy), float(qz)))


@njit
def body_state_to_ned_nb(x, y, z, qw, qx, qy, qz, bu, bv, bw, wx, wy, wz, eta_out, nu_out, r_out) -> None:
    """World position and orientation (quaternion wxyz) and *body-frame* linear and angular
    velocity, all in MuJoCo's frames, as scalars -> eta (6, NED), nu (6, Fossen body) and R_mj
    (9, row-major) written into the given arrays (compiled: the twin's per-tick path)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotmat9_nb(qw, qx, qy, qz)
    eta_out[0] = x
    eta_out[1] = -y
    eta_out[2] = -z
    eta_out[3] = math.atan2(r21, r22)
    eta_out[4] = math.asin(max(-1.0, min(1.0, r20)))
    eta_out[5] = math.atan2(-r10, r00)
    nu_out[0] = bu
    nu_out[1] = -bv
    nu_out[2] = -bw
    nu_out[3] = wx
    nu_out[4] = -wy
    nu_out[5] = -wz
    r_out[0], r_out[1], r_out[2] = r00, r01, r02
    r_out[3], r_out[4], r_out[5] = r10, r11, r12
    r_out[6], r_out[7], r_out[8] = r20, r21, r22


def body_state_to_ned(pos_mj, quat_mj, v_body_mj, w_body_mj) -> tuple[np.ndarray, np.ndarray, tuple[float, ...]]:
    """World position and orientation (quaternion wxyz) and *body-frame* linear and angular
    velocity, all in MuJoCo's frames -> (eta, nu, R_mj as 9 floats, row-major), through
    :func:`body_state_to_ned_nb` (the twin's per-tick conversion; its translational dofs are
    body-frame). Arguments: NumPy arrays or sequences of floats (3, 4, 3, 3 values)."""
    x, y, z = (float(v) for v in pos_mj)
    qw, qx, qy, qz = (float(v) for v in quat_mj)
    bu, bv, bw = (float(v) for v in v_body_mj)
    wx, wy, wz = (float(v) for v in w_body_mj)
    eta, nu, r = np.empty(6), np.empty(6), np.empty(9)
    body_state_to_ned_nb(x, y, z, qw, qx, qy, qz, bu, bv, bw, wx, wy, wz, eta, nu, r)
    return eta, nu, tuple(r.tolist())


@njit
def body_wrench_to_mj_world_nb(X, Y, Z, K, M, N, r_mj9, out) -> None:
    """A body-frame wrench (Fossen, six scalars) -> [force, torque] in MuJoCo's world frame
    written into ``out`` (6,), the layout of one row of ``MjData.xfrc_applied``; ``r_mj9`` is the
    body's MuJoCo rotation (9, row-major). Compiled: the twin's per-tick path."""
    Y, Z, M, N = -Y, -Z, -M, -N  # S: Fossen body -> MuJoCo body
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = (r_mj9[0], r_mj9[1], r_mj9[2], r_mj9[3], r_mj9[4],
                                                   r_mj9[5], r_mj9[6], r_mj9[7], r_mj9[8])
    out[0] = r00 * X + r01 * Y + r02 * Z
    out[1] = r10 * X + r11 * Y + r12 * Z
    out[2] = r20 * X + r21 * Y + r22 * Z
    out[3] = r00 * K + r01 * M + r02 * N
    out[4] = r10 * K + r11 * M + r12 * N
    out[5] = r20 * K + r21 * M + r22 * N


def body_wrench_to_mj_world_r9(wrench_body_ned, r_mj9) -> tuple[float, ...]:
    """:func:`body_wrench_to_mj_world` with the body's MuJoCo rotation given as 9 floats
    (row-major, as :func:`body_state_to_ned` returns it), through :func:`body_wrench_to_mj_world_nb`."""
    X, Y, Z, K, M, N = (float(v) for v in wrench_body_ned)
    out = np.empty(6)
    body_wrench_to_mj_world_nb(X, Y, Z, K, M, N, np.asarray(r_mj9, dtype=float).reshape(9), out)
    return tuple(out.tolist())


@njit(inline="always")
def world_ned_to_body_ned_nb(x, y, z, r_mj9):
    """An earth-frame (NED) vector (three scalars) in the Fossen body frame, R_ned^T v =
    S R_mj^T S v, with the body's MuJoCo rotation ``r_mj9`` (9, row-major); returns 3 floats
    (compiled: the water current seen from the body, per tick)."""
    y, z = -y, -z
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = (r_mj9[0], r_mj9[1], r_mj9[2], r_mj9[3], r_mj9[4],
                                                   r_mj9[5], r_mj9[6], r_mj9[7], r_mj9[8])
    return (r00 * x + r10 * y + r20 * z, -(r01 * x + r11 * y + r21 * z), -(r02 * x + r12 * y + r22 * z))


def world_ned_to_body_ned_r9(v_ned, r_mj9) -> tuple[float, float, float]:
    """:func:`world_ned_to_body_ned_nb` from Python (the body's MuJoCo rotation as 9 floats)."""
    x, y, z = (float(v) for v in v_ned)
    return tuple(float(v) for v in world_ned_to_body_ned_nb(x, y, z, np.asarray(r_mj9, dtype=float).reshape(9)))
