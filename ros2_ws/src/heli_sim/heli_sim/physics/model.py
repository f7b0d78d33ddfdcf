"""Rigid-body model of the small unmanned helicopter, eqs (12)-(15) of Fang et al. (2015).

Frames and units (the paper's, kept inside the core; ROS frames are applied only
on the wire by ``heli_msgs_py.wire.frames``):

* world frame N: north-east-down (NED), metres;
* body frame B: forward-right-down (FRD);
* state ``x = [P V Θ Ω]`` (12,): position P = [x y z] (m, N), velocity
  V = [u v w] (m/s, N), Euler angles Θ = [φ θ ψ] (rad, Z-Y-X), body rates
  Ω = [p q r] (rad/s, B);
* input ``u = [δ_col δ_lon δ_lat δ_ped]`` (rad);
* compounded disturbance ``d = [d_V d_Ω]`` (6,): d_V in m/s² (N), d_Ω in rad/s² (B).

Nothing here imports ROS.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from heli_msgs_py.params.param_file import ParameterError
from heli_msgs_py.wire.frames import euler_zyx_to_matrix
from heli_sim.numerics.columns import SCALAR
from heli_sim.physics.parameters import HELICOPTER

#: Index slices of the state vector.
POS = slice(0, 3)
VEL = slice(3, 6)
ATT = slice(6, 9)
RATE = slice(9, 12)
STATE_DIM = 12
INPUT_DIM = 4

#: Table 1 and Section 5's initial state as the plant's schema declares them.
_TABLE1 = HELICOPTER.defaults("helicopter.")
_X0 = HELICOPTER.defaults("initial_state.")

#: Section 5: P0 = [8 2 1] m, Θ0 = [0 0 0.2] rad (``initial_state.*``).
INITIAL_POSITION_M: tuple[float, float, float] = _X0["position_m"]
INITIAL_EULER_RAD: tuple[float, float, float] = _X0["euler_rad"]


def _rows(flat: tuple[float, ...], width: int) -> tuple[tuple[float, ...], ...]:
    """A row-major matrix given as one list (a ROS double_array) as a tuple of rows."""
    return tuple(tuple(flat[i:i + width]) for i in range(0, len(flat), width))


@dataclass(frozen=True)
class HelicopterParams:
    """Table 1 of the paper. ``A`` is the diagonal of the coefficient matrix in (9).

    The defaults are the schema's ``helicopter.*`` (heli_sim/physics/parameters.py).
    """

    mass_kg: float = _TABLE1["mass_kg"]
    gravity_m_s2: float = _TABLE1["gravity_m_s2"]
    z_w: float = _TABLE1["z_w"]                      # s^-1, Z_w in (13)
    z_col: float = _TABLE1["z_col"]                  # m/(rad s^2), Z_col in (13)
    inertia_kg_m2: tuple[float, float, float] = _TABLE1["inertia_kg_m2"]
    a_diag: tuple[float, float, float] = _TABLE1["a_diag"]
    b_matrix: tuple[tuple[float, ...], ...] = _rows(_TABLE1["b_matrix"], 4)   # B of (10), 3x4
    # Derived matrices, filled in __post_init__ (not parameters).
    A: np.ndarray = field(init=False, repr=False, compare=False)
    B: np.ndarray = field(init=False, repr=False, compare=False)
    J: np.ndarray = field(init=False, repr=False, compare=False)
    coefficients: "ModelCoefficients" = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "A", np.diag(np.asarray(self.a_diag, dtype=float)))
        object.__setattr__(self, "B", np.asarray(self.b_matrix, dtype=float).reshape(3, 4))
        object.__setattr__(self, "J", np.asarray(self.inertia_kg_m2, dtype=float))
        object.__setattr__(self, "coefficients", ModelCoefficients.of(self))

    # Names as they appear in the ROS parameter file.
    PARAMETER_NAMES = tuple(_TABLE1)

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> "HelicopterParams":
        """Build from flattened ROS parameters (``helicopter.mass_kg`` ...), checking each value.

        ``b_matrix`` is the row-major 3x4 matrix B of (10) as 12 numbers.
        """
        prefix = "helicopter."
        kw = HELICOPTER.checked(params, prefix)
        if kw.get("z_col", 1.0) == 0.0:
            raise ParameterError(f"parameter '{prefix}z_col': must be non-zero")
        if "b_matrix" in kw:
            kw["b_matrix"] = _rows(kw["b_matrix"], 4)
        p = cls(**kw)
        if abs(np.linalg.det(p.B[:2, 1:3])) < 1e-9:
            raise ParameterError(f"parameter '{prefix}b_matrix': B1 (rows 1-2, columns lon/lat) "
                                 "is singular")
        if p.B[2, 3] == 0.0:
            raise ParameterError(f"parameter '{prefix}b_matrix': N_ped (row 3, column 4) must be "
                                 "non-zero")
        return p

    def scaled(self, mass_factor: float = 1.0, inertia_factor: float = 1.0) -> "HelicopterParams":
        """The same rotor on a vehicle whose mass and inertia are scaled (model mismatch).

        Table 1 holds specific coefficients: Z_w, Z_col of (13) are force
        derivatives divided by the mass, A and B of (9) are moment derivatives
        divided by the inertia. The rotor's forces and moments stay, so Z_w, Z_col
        scale by 1/mass_factor and A, B by 1/inertia_factor (J⁻¹ Ω × JΩ is
        unchanged by a uniform inertia scale).
        """
        fm, fj = 1.0 / mass_factor, 1.0 / inertia_factor
        return HelicopterParams(
            mass_kg=self.mass_kg * mass_factor, gravity_m_s2=self.gravity_m_s2, z_w=self.z_w * fm,
            z_col=self.z_col * fm,
            inertia_kg_m2=tuple(j * inertia_factor for j in self.inertia_kg_m2),
            a_diag=tuple(a * fj for a in self.a_diag),
            b_matrix=tuple(tuple(b * fj for b in row) for row in self.b_matrix))

    def with_mass_factor(self, factor: float) -> "HelicopterParams":
        """The same rotor on an airframe ``factor`` times as heavy (mass and inertia scaled alike).

        Forces and moments stay, so what (13) and (15) divide by mass or inertia
        scales by 1/factor: Z_w, Z_col (specific thrust) and A, B (moments per
        inertia). The Monte Carlo campaign varies the plant this way while the
        controller keeps the nominal model.
        """
        if not factor > 0.0:
            raise ValueError(f"mass factor must be > 0, got {factor}")
        return self.scaled(factor, factor)


def rotation_matrix(theta: np.ndarray) -> np.ndarray:
    """R(Θ) of eq. (2): body FRD to world NED, Z-Y-X Euler angles."""
    return euler_zyx_to_matrix(float(theta[0]), float(theta[1]), float(theta[2]))


def euler_rate_matrix(theta: np.ndarray) -> np.ndarray:
    """Π(Θ) of eq. (3): Θ̇ = Π(Θ) Ω. Singular at |θ| = π/2 (Assumption 5)."""
    phi, th = float(theta[0]), float(theta[1])
    cf, sf = math.cos(phi), math.sin(phi)
    ct, tt = math.cos(th), math.tan(th)
    return np.array([
        [1.0, sf * tt, cf * tt],
        [0.0, cf, -sf],
        [0.0, sf / ct, cf / ct],
    ])


def skew(omega: np.ndarray) -> np.ndarray:
    """S(Ω) of eq. (17): S(a) b = a × b."""
    p, q, r = float(omega[0]), float(omega[1]), float(omega[2])
    return np.array([[0.0, -r, q], [r, 0.0, -p], [-q, p, 0.0]])


def specific_thrust(params: HelicopterParams, w: float, delta_col: float) -> float:
    """T = -g + Z_w w + Z_col δ_col (m/s², along body z; negative means upward), from (13)."""
    return -params.gravity_m_s2 + params.z_w * w + params.z_col * delta_col


def gyroscopic(params: HelicopterParams, omega: np.ndarray) -> np.ndarray:
    """-J⁻¹ (Ω × JΩ) for diagonal J, the first term of (15)."""
    jx, jy, jz = params.inertia_kg_m2
    p, q, r = float(omega[0]), float(omega[1]), float(omega[2])
    return np.array([
        -(jz - jy) / jx * q * r,
        -(jx - jz) / jy * p * r,
        -(jy - jx) / jz * p * q,
    ])


class ModelCoefficients(NamedTuple):
    """The numbers of Table 1 as the column equations use them: floats for one run, (N,) arrays
    for a batch."""

    g: Any
    z_w: Any
    z_col: Any
    jx: Any
    jy: Any
    jz: Any
    a1: Any
    a2: Any
    a3: Any
    b: Any          # 3 rows of 4 (B of (10), row-major)

    @classmethod
    def of(cls, params: "HelicopterParams") -> "ModelCoefficients":
        jx, jy, jz = (float(v) for v in params.inertia_kg_m2)
        a1, a2, a3 = (float(v) for v in params.a_diag)
        return cls(float(params.gravity_m_s2), float(params.z_w), float(params.z_col),
                   jx, jy, jz, a1, a2, a3,
                   tuple(tuple(float(v) for v in row) for row in params.b_matrix))

    @classmethod
    def stack(cls, params: "Sequence[HelicopterParams]") -> "ModelCoefficients":
        """One (N,) array per coefficient, for N runs."""
        each = [cls.of(p) for p in params]
        cols = [np.array([getattr(c, f) for c in each]) for f in cls._fields[:-1]]
        b = tuple(tuple(np.array([c.b[i][j] for c in each]) for j in range(4)) for i in range(3))
        return cls(*cols, b)


def rotation_columns(xp, phi, th, psi):
    """R(Θ) of eq. (2), Z-Y-X, as its 9 entries row by row (r11 r12 r13 r21 ... r33)."""
    cf, sf = xp.cos(phi), xp.sin(phi)
    ct, st = xp.cos(th), xp.sin(th)
    cp, sp = xp.cos(psi), xp.sin(psi)
    return (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
            ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp,
            -st, sf * ct, cf * ct)


def translational_accel_columns(xp, c: ModelCoefficients, x, u):
    """g e3 + R(Θ) e3 T, eq. (13) without d_V, with T = -g + Z_w w + Z_col δ_col; 3 columns.

    ``x`` is a sequence of the 12 state columns, ``u`` of the 4 input columns.
    """
    _, _, r13, _, _, r23, _, _, r33 = rotation_columns(xp, x[6], x[7], x[8])
    thrust = -c.g + c.z_w * x[5] + c.z_col * u[0]                    # T of (13)
    return r13 * thrust, r23 * thrust, c.g + r33 * thrust            # g e3 + R e3 T


def euler_rate_columns(xp, x):
    """Θ̇ = Π(Θ) Ω, eq. (14) with Π of (3); returns 3 columns."""
    phi, th, p, q, r = x[6], x[7], x[9], x[10], x[11]
    cf, sf = xp.cos(phi), xp.sin(phi)
    ct, st = xp.cos(th), xp.sin(th)
    return (p + (sf * q + cf * r) * (st / ct),
            cf * q - sf * r,
            (sf * q + cf * r) / ct)


def angular_accel_columns(c: ModelCoefficients, x, u):
    """-J⁻¹ Ω × JΩ + AΩ + Bu, eq. (15) without d_Ω (J diagonal); returns 3 columns."""
    p, q, r = x[9], x[10], x[11]
    d_col, d_lon, d_lat, d_ped = u
    (b10, b11, b12, b13), (b20, b21, b22, b23), (b30, b31, b32, b33) = c.b
    return (-(c.jz - c.jy) / c.jx * q * r + c.a1 * p
            + b10 * d_col + b11 * d_lon + b12 * d_lat + b13 * d_ped,
            -(c.jx - c.jz) / c.jy * p * r + c.a2 * q
            + b20 * d_col + b21 * d_lon + b22 * d_lat + b23 * d_ped,
            -(c.jy - c.jx) / c.jz * p * q + c.a3 * r
            + b30 * d_col + b31 * d_lon + b32 * d_lat + b33 * d_ped)


def derivative_columns(xp, c: ModelCoefficients, x, u, d):
    """ẋ of eqs (12)-(15) as 12 columns: d = [d_V d_Ω] enters (13) and (15) additively."""
    av = translational_accel_columns(xp, c, x, u)
    ew = euler_rate_columns(xp, x)
    aw = angular_accel_columns(c, x, u)
    return (x[3], x[4], x[5],                                        # (12)
            av[0] + d[0], av[1] + d[1], av[2] + d[2],                # (13)
            ew[0], ew[1], ew[2],                                     # (14)
            aw[0] + d[3], aw[1] + d[4], aw[2] + d[5])                # (15)


def translational_accel_nominal(params: HelicopterParams, x: np.ndarray,
                                u: np.ndarray) -> np.ndarray:
    """g e3 + R(Θ) e3 T, eq. (13) without d_V."""
    return np.array(translational_accel_columns(SCALAR, params.coefficients, x.tolist(),
                                                u.tolist()))


def angular_accel_nominal(params: HelicopterParams, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """-J⁻¹ Ω × JΩ + AΩ + Bu, eq. (15) without d_Ω."""
    return np.array(angular_accel_columns(params.coefficients, x.tolist(), u.tolist()))


def derivatives(params: HelicopterParams, x: np.ndarray, u: np.ndarray,
                d: np.ndarray) -> np.ndarray:
    """ẋ of eqs (12)-(15) for state x (12,), input u (4,) and disturbance d = [d_V d_Ω] (6,).

    Evaluated on floats through :func:`derivative_columns` (it runs four times
    per RK4 step, where numpy's per-call cost on 3-vectors would dominate);
    the batch engine calls the same function on (N,) columns. The tests check
    it against the matrix forms R(Θ) (2), Π(Θ) (3), A and B (9)-(10).
    """
    return np.array(derivative_columns(SCALAR, params.coefficients, x.tolist(), u.tolist(),
                                       d.tolist()))


def initial_state(position_m=INITIAL_POSITION_M, euler_rad=INITIAL_EULER_RAD) -> np.ndarray:
    """The state at rest at ``position_m``, ``euler_rad``; by default Section 5's P0 and Θ0."""
    x = np.zeros(STATE_DIM)
    x[POS] = position_m
    x[ATT] = euler_rad
    return x
