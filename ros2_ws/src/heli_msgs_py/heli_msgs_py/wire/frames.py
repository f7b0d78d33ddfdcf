"""Frame conventions: the paper's NED/FRD inside the core, REP 103 ENU/FLU on the wire.

Pure numpy, no rclpy: the offline simulator passes its signals through the
same functions as the nodes, so both compute the same numbers to the last bit.

* world: NED (core) ↔ ENU ``odom`` (wire): (x_E, y_N, z_U) = (y_NED, x_NED, -z_NED)
* body:  FRD (core) ↔ FLU ``base_link`` (wire): (x, y, z)_FLU = (x, -y, -z)_FRD
* orientation: R_ENU←FLU = W R_NED←FRD F with W, F the two permutations above;
  quaternions are (x, y, z, w), Hamilton, as in geometry_msgs.
* nav_msgs/Odometry: pose in ``odom``, twist in ``base_link`` (child frame), so
  the linear velocity on the wire is the body-frame velocity v_FLU = F Rᵀ V.

The wire tuple of a state is (position_enu, quaternion_xyzw, velocity_flu,
rates_flu), each a numpy array.
"""

from __future__ import annotations

import math

import numpy as np

#: NED ↔ ENU world permutation (its own inverse).
W = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: FRD ↔ FLU body flip (its own inverse).
F = np.diag([1.0, -1.0, -1.0])


def ned_to_enu(v: np.ndarray) -> np.ndarray:
    """A world-frame vector NED → ENU (exact: a permutation and a sign)."""
    return np.array([v[1], v[0], -v[2]], dtype=np.float64)


enu_to_ned = ned_to_enu  # the permutation is an involution


def frd_to_flu(v: np.ndarray) -> np.ndarray:
    """A body-frame vector FRD → FLU (exact)."""
    return np.array([v[0], -v[1], -v[2]], dtype=np.float64)


flu_to_frd = frd_to_flu


def euler_zyx_to_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = Rz(ψ) Ry(θ) Rx(φ), eq. (2) of the paper."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ])


def matrix_to_euler_zyx(R: np.ndarray) -> np.ndarray:
    """[φ θ ψ] of R = Rz(ψ) Ry(θ) Rx(φ), θ ∈ [-π/2, π/2]."""
    return np.array([math.atan2(R[2, 1], R[2, 2]),
                     -math.asin(max(-1.0, min(1.0, R[2, 0]))),
                     math.atan2(R[1, 0], R[0, 0])])


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) with w >= 0 of a rotation matrix (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.array(q)
    return -q if q[3] < 0.0 else q


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a (x, y, z, w) quaternion (normalised first)."""
    x, y, z, w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0.0 or not math.isfinite(n):
        raise ValueError("quaternion cannot be normalised: its norm is zero or not finite")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def attitude_ned_to_enu_quaternion(euler_ned: np.ndarray) -> np.ndarray:
    """Quaternion of the FLU body in ENU ``odom`` for Euler angles [φ θ ψ] of FRD in NED."""
    R = euler_zyx_to_matrix(*(float(a) for a in euler_ned))
    return matrix_to_quaternion(W @ R @ F)


def enu_quaternion_to_attitude_ned(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Euler [φ θ ψ] NED/FRD, R_NED←FRD) of a FLU-in-ENU quaternion."""
    R = W @ quaternion_to_matrix(q) @ F
    return matrix_to_euler_zyx(R), R


def yaw_ned_to_enu(psi: float) -> float:
    """Heading: ψ_ENU = π/2 - ψ_NED (both about their own up/down axis)."""
    return math.pi / 2 - psi


yaw_enu_to_ned = yaw_ned_to_enu


def yaw_quaternion(yaw_enu: float) -> np.ndarray:
    """(x, y, z, w) for a pure rotation about ENU z."""
    return np.array([0.0, 0.0, math.sin(yaw_enu / 2), math.cos(yaw_enu / 2)])


def quaternion_yaw(q: np.ndarray) -> float:
    """ENU yaw of a quaternion (the Z of a Z-Y-X decomposition)."""
    x, y, z, w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def state_to_wire(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Core state [P V Θ Ω] (NED/FRD) → (position ENU, quaternion FLU-in-ENU, velocity FLU,
    rates FLU)."""
    R = euler_zyx_to_matrix(float(x[6]), float(x[7]), float(x[8]))
    q = matrix_to_quaternion(W @ R @ F)
    v_body_frd = R.T @ x[3:6]
    return ned_to_enu(x[0:3]), q, frd_to_flu(v_body_frd), frd_to_flu(x[9:12])


def wire_to_state(pos_enu: np.ndarray, q_xyzw: np.ndarray, vel_flu: np.ndarray,
                  rates_flu: np.ndarray) -> np.ndarray:
    """Inverse of :func:`state_to_wire`: the core state as a node receives it."""
    euler, R = enu_quaternion_to_attitude_ned(q_xyzw)
    x = np.empty(12)
    x[0:3] = enu_to_ned(pos_enu)
    x[3:6] = R @ flu_to_frd(vel_flu)
    x[6:9] = euler
    x[9:12] = flu_to_frd(rates_flu)
    return x


def state_through_wire(x: np.ndarray) -> np.ndarray:
    """The state as every odometry subscriber decodes it, round-off of the conversions included."""
    return wire_to_state(*state_to_wire(x))


def reference_to_wire(ref_array: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                      float, float, float]:
    """Reference [pos vel acc ψ ψ̇ ψ̈] (NED) → (pos, vel, acc ENU, yaw, yaw rate, yaw acc ENU)."""
    a = ref_array
    return (ned_to_enu(a[0:3]), ned_to_enu(a[3:6]), ned_to_enu(a[6:9]),
            yaw_ned_to_enu(float(a[9])), -float(a[10]), -float(a[11]))


def wire_to_reference(pos, vel, acc, yaw_q: np.ndarray, yaw_rate: float,
                      yaw_acc: float) -> np.ndarray:
    """Inverse of :func:`reference_to_wire`, with yaw carried as a quaternion as on the wire."""
    return np.concatenate((enu_to_ned(pos), enu_to_ned(vel), enu_to_ned(acc),
                           np.array([yaw_enu_to_ned(quaternion_yaw(yaw_q)), -yaw_rate, -yaw_acc])))


def reference_through_wire(ref_array: np.ndarray) -> np.ndarray:
    pos, vel, acc, yaw, yaw_rate, yaw_acc = reference_to_wire(ref_array)
    return wire_to_reference(pos, vel, acc, yaw_quaternion(yaw), yaw_rate, yaw_acc)


def disturbance_to_wire(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[d_V (NED) d_Ω (FRD)] → (linear ENU, angular FLU), exact."""
    return ned_to_enu(d[0:3]), frd_to_flu(d[3:6])


def wire_to_disturbance(linear_enu: np.ndarray, angular_flu: np.ndarray) -> np.ndarray:
    return np.concatenate([enu_to_ned(linear_enu), flu_to_frd(angular_flu)])
