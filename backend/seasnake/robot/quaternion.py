"""Quaternion conventions: the one place where component order is converted.

Pinocchio stores the free-flyer attitude in ``q[3:7]`` as (x, y, z, w); the recording, the
controllers and viser use (w, x, y, z). Every quaternion here is a Hamilton quaternion of the
rotation BODY -> NED (Fossen 2021, eq. 2.54-2.72); arrays may carry leading batch axes.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

# Index maps between the two orders; a quaternion reordered twice is unchanged.
_XYZW_TO_WXYZ = [3, 0, 1, 2]
_WXYZ_TO_XYZW = [1, 2, 3, 0]


def wxyz_from_xyzw(q_xyzw: np.ndarray) -> np.ndarray:
    """(..., 4) x, y, z, w -> (..., 4) w, x, y, z (a copy)."""
    return np.asarray(q_xyzw, dtype=float)[..., _XYZW_TO_WXYZ]


def xyzw_from_wxyz(q_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) w, x, y, z -> (..., 4) x, y, z, w (a copy)."""
    return np.asarray(q_wxyz, dtype=float)[..., _WXYZ_TO_XYZW]


def head_wxyz(q: np.ndarray) -> np.ndarray:
    """(..., 4) head attitude w, x, y, z of Pinocchio configurations (..., nq) whose free-flyer
    quaternion is ``q[..., 3:7]`` (x, y, z, w)."""
    return wxyz_from_xyzw(np.asarray(q)[..., 3:7])


def matrix_from_wxyz(q_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions w, x, y, z -> (..., 3, 3) rotations BODY -> NED (Fossen eq. 2.72).

    Not normalised here: callers holding a drifting quaternion normalise it first."""
    q = np.asarray(q_wxyz, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions w, x, y, z with w >= 0.

    Eigen's (Shepperd's) method through ``pin.Quaternion``; q and -q are the same rotation, the
    sign is fixed so that equal rotations give equal quaternions."""
    R = np.asarray(R, dtype=float)
    flat = R.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for k, Rk in enumerate(flat):
        out[k] = pin.Quaternion(Rk).coeffs()[_XYZW_TO_WXYZ]
    out *= np.where(out[:, :1] < 0, -1.0, 1.0)
    return out.reshape(R.shape[:-2] + (4,))


def wxyz_from_rpy(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """(4,) w, x, y, z of Fossen's zyx Euler angles R = Rz(yaw) Ry(pitch) Rx(roll) (eq. 2.18):
    positive pitch raises the nose. Euler angles enter only at the edges (mission files)."""
    return wxyz_from_matrix(pin.rpy.rpyToMatrix(roll_rad, pitch_rad, yaw_rad))
