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

The state and reference conversions are written on scalars (``*_scalars``, ``*_into``): the
permutations W and F as index swaps and sign flips (exact), the products as sums in a fixed
order. The node path (``state_to_wire`` in the plant, ``wire_to_state`` in a subscriber) and the
offline loops' ``state_through_wire_into`` run the very same operations, and the compiled loop
runs them without allocating an array.
"""

from __future__ import annotations

import math

import numpy as np

#: The command's channels in order: the paper's inputs [δ_col, δ_lon, δ_lat, δ_ped] of (12)-(15),
#: the joint names the command's JointState carries, the columns of timeseries.npz's ``u``.
INPUT_NAMES = ("delta_col", "delta_lon", "delta_lat", "delta_ped")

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


def rotation_of_euler_zyx_scalars(phi: float, theta: float, psi: float) -> tuple[float, ...]:
    """R = Rz(ψ) Ry(θ) Rx(φ), eq. (2) of the paper, row by row (9 floats)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
            ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp,
            -st, sf * ct, cf * ct)


def euler_zyx_to_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = Rz(ψ) Ry(θ) Rx(φ), eq. (2) of the paper."""
    return np.array(rotation_of_euler_zyx_scalars(phi, theta, psi)).reshape(3, 3)


def euler_zyx_of_matrix_scalars(r00: float, r10: float, r20: float, r21: float,
                                r22: float) -> tuple[float, float, float]:
    """(φ, θ, ψ) of R = Rz(ψ) Ry(θ) Rx(φ) from the five entries they depend on."""
    return (math.atan2(r21, r22), -math.asin(max(-1.0, min(1.0, r20))), math.atan2(r10, r00))


def matrix_to_euler_zyx(R: np.ndarray) -> np.ndarray:
    """[φ θ ψ] of R = Rz(ψ) Ry(θ) Rx(φ), θ ∈ [-π/2, π/2]."""
    return np.array(euler_zyx_of_matrix_scalars(R[0, 0], R[1, 0], R[2, 0], R[2, 1], R[2, 2]))


def quaternion_of_matrix_scalars(m00: float, m01: float, m02: float, m10: float, m11: float,
                                 m12: float, m20: float, m21: float, m22: float
                                 ) -> tuple[float, float, float, float]:
    """(x, y, z, w) with w >= 0 of the rotation matrix given row by row (Shepperd's method)."""
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        qx, qy, qz, qw = (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        qx, qy, qz, qw = 0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        qx, qy, qz, qw = (m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        qx, qy, qz, qw = (m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s
    if qw < 0.0:
        return -qx, -qy, -qz, -qw
    return qx, qy, qz, qw


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) with w >= 0 of a rotation matrix (Shepperd's method)."""
    return np.array(quaternion_of_matrix_scalars(R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1],
                                                 R[1, 2], R[2, 0], R[2, 1], R[2, 2]))


def rotation_of_quaternion_scalars(x: float, y: float, z: float, w: float) -> tuple[float, ...]:
    """The rotation matrix, row by row (9 floats), of the quaternion (x, y, z, w) normalised."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0.0 or not math.isfinite(n):
        raise ValueError("quaternion cannot be normalised: its norm is zero or not finite")
    x, y, z, w = x / n, y / n, z / n, w / n
    return (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y))


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a (x, y, z, w) quaternion (normalised first)."""
    return np.array(rotation_of_quaternion_scalars(float(q[0]), float(q[1]), float(q[2]),
                                                   float(q[3]))).reshape(3, 3)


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


def quaternion_yaw_scalars(x: float, y: float, z: float, w: float) -> float:
    """ENU yaw of the quaternion (x, y, z, w) (the Z of a Z-Y-X decomposition)."""
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quaternion_yaw(q: np.ndarray) -> float:
    """ENU yaw of a quaternion (the Z of a Z-Y-X decomposition)."""
    return quaternion_yaw_scalars(float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def state_to_wire_scalars(x: np.ndarray) -> tuple[float, ...]:
    """:func:`state_to_wire` as 13 floats: position ENU (3), quaternion FLU-in-ENU (x y z w),
    velocity FLU (3), rates FLU (3)."""
    # R_NED<-FRD, eq. (2)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_of_euler_zyx_scalars(x[6], x[7], x[8])
    # W R F: rows 1, 0, -2 of R; columns 1 and 2 negated
    qx, qy, qz, qw = quaternion_of_matrix_scalars(r10, -r11, -r12, r00, -r01, -r02,
                                                  -r20, r21, r22)
    # the body velocity v_FRD = R^T V
    v0 = r00 * x[3] + r10 * x[4] + r20 * x[5]
    v1 = r01 * x[3] + r11 * x[4] + r21 * x[5]
    v2 = r02 * x[3] + r12 * x[4] + r22 * x[5]
    return (x[1], x[0], -x[2], qx, qy, qz, qw, v0, -v1, -v2, x[9], -x[10], -x[11])


def state_to_wire(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Core state [P V Θ Ω] (NED/FRD) → (position ENU, quaternion FLU-in-ENU, velocity FLU,
    rates FLU)."""
    w = np.array(state_to_wire_scalars(x), dtype=np.float64)
    return w[0:3], w[3:7], w[7:10], w[10:13]


def wire_to_state_into(px: float, py: float, pz: float, qx: float, qy: float, qz: float,
                       qw: float, vx: float, vy: float, vz: float, wx: float, wy: float,
                       wz: float, out: np.ndarray) -> None:
    """:func:`wire_to_state` of the 13 wire floats, written to ``out`` (12)."""
    # the rotation of FLU in ENU (as quaternion_to_matrix), then R_NED<-FRD = W Q F
    q00, q01, q02, q10, q11, q12, q20, q21, q22 = rotation_of_quaternion_scalars(qx, qy, qz, qw)
    r00, r01, r02 = q10, -q11, -q12
    r10, r11, r12 = q00, -q01, -q02
    r20, r21, r22 = -q20, q21, q22
    out[0], out[1], out[2] = py, px, -pz
    f0, f1, f2 = vx, -vy, -vz                   # velocity FLU -> FRD, then V = R v
    out[3] = r00 * f0 + r01 * f1 + r02 * f2
    out[4] = r10 * f0 + r11 * f1 + r12 * f2
    out[5] = r20 * f0 + r21 * f1 + r22 * f2
    out[6], out[7], out[8] = euler_zyx_of_matrix_scalars(r00, r10, r20, r21, r22)
    out[9], out[10], out[11] = wx, -wy, -wz


def wire_to_state(pos_enu: np.ndarray, q_xyzw: np.ndarray, vel_flu: np.ndarray,
                  rates_flu: np.ndarray) -> np.ndarray:
    """Inverse of :func:`state_to_wire`: the core state as a node receives it."""
    x = np.empty(12)
    wire_to_state_into(float(pos_enu[0]), float(pos_enu[1]), float(pos_enu[2]),
                       float(q_xyzw[0]), float(q_xyzw[1]), float(q_xyzw[2]), float(q_xyzw[3]),
                       float(vel_flu[0]), float(vel_flu[1]), float(vel_flu[2]),
                       float(rates_flu[0]), float(rates_flu[1]), float(rates_flu[2]), x)
    return x


def state_through_wire_into(x: np.ndarray, out: np.ndarray) -> None:
    """:func:`state_through_wire` written to ``out``, without an intermediate array."""
    w = state_to_wire_scalars(x)
    wire_to_state_into(w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8], w[9], w[10],
                       w[11], w[12], out)


def state_through_wire(x: np.ndarray) -> np.ndarray:
    """The state as every odometry subscriber decodes it, round-off of the conversions included."""
    out = np.empty(12)
    state_through_wire_into(x, out)
    return out


def reference_to_wire(ref_array: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                      float, float, float]:
    """Reference [pos vel acc ψ ψ̇ ψ̈] (NED) → (pos, vel, acc ENU, yaw, yaw rate, yaw acc ENU)."""
    a = ref_array
    return (ned_to_enu(a[0:3]), ned_to_enu(a[3:6]), ned_to_enu(a[6:9]),
            yaw_ned_to_enu(float(a[9])), -float(a[10]), -float(a[11]))


def wire_to_reference(pos, vel, acc, yaw_q: np.ndarray, yaw_rate: float,
                      yaw_acc: float) -> np.ndarray:
    """Inverse of :func:`reference_to_wire`, with yaw carried as a quaternion as on the wire
    (built from scalars: the lockstep controller decodes one such point per step)."""
    return np.array([pos[1], pos[0], -pos[2], vel[1], vel[0], -vel[2], acc[1], acc[0], -acc[2],
                     yaw_enu_to_ned(quaternion_yaw_scalars(float(yaw_q[0]), float(yaw_q[1]),
                                                           float(yaw_q[2]), float(yaw_q[3]))),
                     -yaw_rate, -yaw_acc], dtype=np.float64)


def reference_through_wire_into(ref_array: np.ndarray, out: np.ndarray) -> None:
    """:func:`reference_through_wire` written to ``out``: the positions, velocities and
    accelerations go and come back exactly (a permutation and a sign), the yaw through its
    quaternion (yaw_quaternion, then quaternion_yaw), the yaw rate and acceleration through
    two sign flips."""
    for i in range(9):
        out[i] = ref_array[i]
    yaw = yaw_ned_to_enu(ref_array[9])
    half = yaw / 2
    out[9] = yaw_enu_to_ned(quaternion_yaw_scalars(0.0, 0.0, math.sin(half), math.cos(half)))
    out[10] = -(-ref_array[10])
    out[11] = -(-ref_array[11])


def reference_through_wire(ref_array: np.ndarray) -> np.ndarray:
    """The reference as every trajectory subscriber decodes it."""
    out = np.empty(12)
    reference_through_wire_into(ref_array, out)
    return out


def disturbance_to_wire_scalars(d) -> tuple[float, ...]:
    """[d_V (NED) d_Ω (FRD)] → linear ENU (3), angular FLU (3), exact (as ned_to_enu and
    frd_to_flu)."""
    return (d[1], d[0], -d[2], d[3], -d[4], -d[5])


# the permutation and the signs are involutions: the same expression both ways
wire_to_disturbance_scalars = disturbance_to_wire_scalars


def disturbance_to_wire(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[d_V (NED) d_Ω (FRD)] → (linear ENU, angular FLU), exact."""
    w = disturbance_to_wire_scalars(d)
    return np.array(w[0:3], dtype=np.float64), np.array(w[3:6], dtype=np.float64)


def wire_to_disturbance(linear_enu: np.ndarray, angular_flu: np.ndarray) -> np.ndarray:
    """(linear ENU, angular FLU) → [d_V (NED) d_Ω (FRD)], exact."""
    return np.array(wire_to_disturbance_scalars((*linear_enu[0:3], *angular_flu[0:3])),
                    dtype=np.float64)
