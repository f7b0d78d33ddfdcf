"""Super-twisting building blocks of Fang et al. (2015), discretised at a fixed period.

* :class:`SuperTwistingLaw` — multivariable super-twisting control law (85);
* :class:`SuperTwistingObserver` — the state-like observer (31)/(32) for one
  channel group (V or Ω);
* :class:`StaDifferentiator` — the super-twisting exact differentiator (89).

Each is discretised at the period ``h`` it is called with (the control period), in one
of two ways (``controller.discretization``):

* ``explicit`` — forward Euler, the multivalued sign s/‖s‖ taken at the sample: in
  discrete time the loop then chatters at the sample rate (numerical chattering);
* ``implicit`` — backward Euler in the discontinuous terms (Brogliato, Polyakov and
  Efimov, "The implicit discretization of the super-twisting sliding-mode control
  algorithm", IEEE TAC, 2020; for the differentiator, Mojallizadeh, Brogliato and
  Acary, "Discrete-time differentiators: design and comparative analysis", 2021): the
  sign is the one of the state at the end of the step, found by solving the step's
  generalized equation exactly (:func:`implicit_step_columns`), which removes the
  numerical chattering without changing the continuous-time design.

The unit vector s/‖s‖ and s/‖s‖^{1/2} are defined as 0 at s = 0, so nothing divides by
zero and no NaN appears.
"""

from __future__ import annotations

import numpy as np

from heli_sim.numerics.columns import SCALAR


def _norm(xp, s):
    acc = s[0] * s[0]
    for c in s[1:]:
        acc = acc + c * c
    return xp.sqrt(acc)


def unit_columns(xp, s):
    """s/‖s‖ over the columns of s, and 0 at s = 0 (the multivariable sign of (85))."""
    n = _norm(xp, s)
    pos = n > 0.0
    inv = 1.0 / xp.where(pos, n, 1.0)
    return [xp.where(pos, c * inv, 0.0 * c) for c in s]


def sqrt_unit_columns(xp, s):
    """s/‖s‖^{1/2} over the columns of s, and 0 at s = 0."""
    n = _norm(xp, s)
    pos = n > 0.0
    inv = 1.0 / xp.sqrt(xp.where(pos, n, 1.0))
    return [xp.where(pos, c * inv, 0.0 * c) for c in s]


def implicit_step_columns(xp, w, a, b, c):
    """The solution s of  a·s + b·s/‖s‖^{1/2} + c·Sgn(s) ∋ w  (a, b, c > 0) over the columns
    w, as (‖s‖^{1/2}, n) with s = ‖s‖·n and n ∈ Sgn(s) the selected unit vector.

    Every implicit step of this module is this equation (Brogliato et al. 2020's, written for
    the multivariable sign s/‖s‖, which keeps it radial): for ‖w‖ <= c the step
    ends on the sliding set, s = 0 and n = w/c (‖n‖ <= 1); otherwise n = w/‖w‖ and
    ρ = ‖s‖^{1/2} is the positive root of a ρ² + b ρ + c = ‖w‖, taken in the form that loses
    no digits when ‖w‖ - c is small against b²/a.
    """
    nw = _norm(xp, w)
    outside = nw > c
    excess = xp.where(outside, nw - c, 0.0 * nw)
    root = 2.0 * excess / (b + xp.sqrt(b * b + 4.0 * a * excess))
    inv = 1.0 / xp.where(outside, nw, c + 0.0 * nw)
    return root, [wi * inv for wi in w]


def unit(s: np.ndarray) -> np.ndarray:
    """s/‖s‖, and 0 at s = 0 (the multivariable sign of (85))."""
    return np.array(unit_columns(SCALAR, s.tolist()), dtype=float).reshape(np.shape(s))


def sqrt_unit(s: np.ndarray) -> np.ndarray:
    """s/‖s‖^{1/2}, and 0 at s = 0."""
    return np.array(sqrt_unit_columns(SCALAR, s.tolist()), dtype=float).reshape(np.shape(s))


class SuperTwistingLaw:
    """Multivariable super-twisting law (85)::

        v = -λ s/‖s‖^{1/2} - k_lin s + z,     ż = -α s/‖s‖

    ``k_lin = 0`` is the paper's law; ``k_lin > 0`` restores the linear term of
    the multivariable algorithm of ref. [23] (Nagesh & Edwards), which the paper
    removed (Remark 3, third point).

    Parameters
    ----------
    dim : int
        Size m of s.
    lam, alpha : float
        λ and α of (85), > 0.
    k_lin : float
        Linear gain, >= 0 (1/s).
    implicit : bool
        Backward Euler in the discontinuous terms (module docstring) instead of forward Euler.
    """

    def __init__(self, dim: int, lam: float, alpha: float, k_lin: float = 0.0,
                 implicit: bool = False):
        if not (lam > 0 and alpha > 0 and k_lin >= 0):
            raise ValueError("super-twisting gains must be λ>0, α>0, k_lin>=0; "
                             f"got {lam}, {alpha}, {k_lin}")
        self.dim, self.lam, self.alpha, self.k_lin = dim, lam, alpha, k_lin
        self.implicit = implicit
        self.state = self.initial_state(0.0)

    def initial_state(self, zero):
        """z = 0, as columns (``zero`` is 0.0 or a (N,) array of zeros)."""
        return [zero] * self.dim

    @property
    def z(self) -> np.ndarray:
        return np.array(self.state, dtype=float)

    def reset(self) -> None:
        self.state = self.initial_state(0.0)

    def advance(self, xp, s, z, h):
        """(v, z') of (85) for the columns s and integral state z, over one period h."""
        if self.implicit:
            return self._advance_implicit(xp, s, z, h)
        su = sqrt_unit_columns(xp, s)
        un = unit_columns(xp, s)
        v = [-self.lam * a - self.k_lin * si + zi for a, si, zi in zip(su, s, z)]
        ha = h * self.alpha
        return v, [zi - ha * b for zi, b in zip(z, un)]

    def _advance_implicit(self, xp, s, z, h):
        """(85) by backward Euler on ṡ = v (Brogliato et al. 2020): the v that
        takes s to s̃ in one period, s̃ = s + h(-λ s̃/‖s̃‖^{1/2} - k_lin s̃ + z'), z' = z - hα n,
        n ∈ Sgn(s̃). On the sliding set (s̃ = 0) v = -s/h: a perturbation δ of ṡ = v + δ leaves
        s at h·δ after each period, with v ≈ -δ and no switching."""
        ha = h * self.alpha
        root, n = implicit_step_columns(xp, [si + h * zi for si, zi in zip(s, z)],
                                        1.0 + h * self.k_lin, h * self.lam, h * ha)
        z_new = [zi - ha * ni for zi, ni in zip(z, n)]
        gain = self.lam * root + self.k_lin * root * root
        return [-gain * ni + zi for ni, zi in zip(n, z_new)], z_new

    def __call__(self, s: np.ndarray, h: float) -> np.ndarray:
        """v for sliding variable ``s``; advances z by one period ``h``."""
        v, self.state = self.advance(SCALAR, s.tolist(), self.state, h)
        return np.array(v)


class SignLaw:
    """First-order sliding-mode reaching law v = -k sign(s) - k_lin s, component-wise (the BSMC
    baseline).

    ``k_lin = 0`` is the pure switching term; ``k_lin > 0`` is the classic
    "constant plus proportional rate" reaching law.
    """

    def __init__(self, dim: int, k: float, k_lin: float = 0.0):
        if not (k > 0 and k_lin >= 0):
            raise ValueError(f"switching gains must be k>0, k_lin>=0; got {k}, {k_lin}")
        self.dim, self.k, self.k_lin = dim, k, k_lin
        self.state: list = []

    def initial_state(self, zero):
        return []

    def reset(self) -> None:
        pass

    def advance(self, xp, s, z, h):
        """(v, no state) of the sign law for the columns s."""
        return [-self.k * xp.sign(si) - self.k_lin * si for si in s], z

    def __call__(self, s: np.ndarray, h: float) -> np.ndarray:
        return np.array(self.advance(SCALAR, s.tolist(), [], h)[0])


class SuperTwistingObserver:
    """State-like super-twisting observer (31)/(32) for ẋ = f(·) + d::

        x̂̇ = f + d̂,   d̂ = λ e/‖e‖^{1/2} + z,   ż = α e/‖e‖,   e = x - x̂

    Call :meth:`estimate` with each measurement, then :meth:`propagate` with the
    nominal derivative f over the following period. ``implicit``: the error dynamics
    ė = d - d̂ by backward Euler in the discontinuous terms (module docstring).
    """

    def __init__(self, dim: int, lam: float, alpha: float, implicit: bool = False):
        if not (lam > 0 and alpha > 0):
            raise ValueError(f"observer gains must be > 0, got λ={lam}, α={alpha}")
        self.dim, self.lam, self.alpha = dim, lam, alpha
        self.implicit = implicit
        self.x_hat: np.ndarray | None = None
        self.z = np.zeros(dim)
        self.n = np.zeros(dim)
        self.d_hat = np.zeros(dim)

    def estimate_columns(self, xp, x_meas, x_hat, z, h):
        """(n, d̂) of (31)/(32) for the measured columns x_meas, n the sign z moves along.

        Explicit: e = x - x̂, d̂ = λ e/‖e‖^{1/2} + z, n = e/‖e‖. Implicit: the error ẽ the
        step would leave without a disturbance, ẽ = e - h(λ ẽ/‖ẽ‖^{1/2} + z + hα n),
        n ∈ Sgn(ẽ), and d̂ = λ ẽ/‖ẽ‖^{1/2} + z + hα n (on the sliding set, d̂ = e/h).
        """
        e = [a - b for a, b in zip(x_meas, x_hat)]
        if self.implicit:
            ha = h * self.alpha
            root, n = implicit_step_columns(xp, [ei - h * zi for ei, zi in zip(e, z)], 1.0,
                                            h * self.lam, h * ha)
            return n, [(self.lam * root + ha) * ni + zi for ni, zi in zip(n, z)]
        return (unit_columns(xp, e),
                [self.lam * a + zi for a, zi in zip(sqrt_unit_columns(xp, e), z)])

    def propagate_columns(self, xp, f_nominal, x_hat, z, n, d_hat, h):
        """(x̂', z') over one period h: x̂̇ = f + d̂ (forward Euler in the model), ż = α n."""
        ha = h * self.alpha
        return ([xh + h * (f + d) for xh, f, d in zip(x_hat, f_nominal, d_hat)],
                [zi + ha * b for zi, b in zip(z, n)])

    def estimate(self, x_meas: np.ndarray, h: float | None = None) -> np.ndarray:
        """d̂ at the time of ``x_meas``, the period ``h`` ahead (implicit only). The first call
        initialises x̂ = x."""
        if h is None:
            if self.implicit:
                raise ValueError("the implicit observer's estimate needs the period h")
            h = 0.0
        if self.x_hat is None:
            self.x_hat = np.array(x_meas, dtype=float)
        n, d_hat = self.estimate_columns(SCALAR, np.asarray(x_meas, dtype=float).tolist(),
                                         self.x_hat.tolist(), self.z.tolist(), h)
        self.n, self.d_hat = np.array(n), np.array(d_hat)
        return self.d_hat

    def propagate(self, f_nominal: np.ndarray, h: float) -> None:
        """Advance x̂ and z over one period with the last estimate."""
        if self.x_hat is None:
            raise RuntimeError("propagate() before the first estimate()")
        x_hat, z = self.propagate_columns(SCALAR, np.asarray(f_nominal, dtype=float).tolist(),
                                          self.x_hat.tolist(), self.z.tolist(), self.n.tolist(),
                                          self.d_hat.tolist(), h)
        self.x_hat, self.z = np.array(x_hat), np.array(z)


class StaDifferentiator:
    """Super-twisting exact differentiator (89), one per component of a vector signal::

        x̂̇ = -k1 |x̂ - x|^{1/2} sign(x̂ - x) + v̂,    v̂̇ = -k2 sign(x̂ - x)

    :meth:`__call__` takes the sample x(t_k) and returns v̂, the estimate of ẋ(t_k).
    The first sample initialises x̂ = x and v̂ = 0. ``implicit``: the sign of x̂ - x taken
    at the end of the step (module docstring).
    """

    def __init__(self, dim: int, k1: float, k2: float, implicit: bool = False):
        if not (k1 > 0 and k2 > 0):
            raise ValueError(f"differentiator gains must be > 0, got k1={k1}, k2={k2}")
        self.dim, self.k1, self.k2 = dim, k1, k2
        self.implicit = implicit
        self.state = None

    def reset(self) -> None:
        self.state = None

    @property
    def x_hat(self) -> np.ndarray | None:
        return None if self.state is None else np.array(self.state[0], dtype=float)

    @property
    def v_hat(self) -> np.ndarray:
        return np.zeros(self.dim) if self.state is None else np.array(self.state[1], dtype=float)

    def advance(self, xp, x, state, h):
        """(v̂, state') of (89) for the sample columns x.

        ``state`` = (x̂, v̂) columns, or None before the first sample.
        """
        if state is None:
            zero = [0.0 * c for c in x]
            return zero, (list(x), zero)
        x_hat, v_hat = state
        k2h = h * self.k2
        if self.implicit:
            return self._advance_implicit(xp, x, x_hat, v_hat, h)
        nx, nv = [], []
        for xh, vh, xi in zip(x_hat, v_hat, x):
            err = xh - xi
            sgn = xp.sign(err)
            nx.append(xh + h * (-self.k1 * xp.sqrt(xp.abs(err)) * sgn + vh))
            nv.append(vh - k2h * sgn)
        return nv, (nx, nv)

    def _advance_implicit(self, xp, x, x_hat, v_hat, h):
        """(89) by backward Euler in the signs, per component (Mojallizadeh, Brogliato and
        Acary 2021, the implicit super-twisting differentiator): σ = x̂' - x solves
        σ = x̂ - x + h(-k1 |σ|^{1/2} sign σ + v̂'), v̂' = v̂ - h k2 n, n ∈ Sgn(σ)."""
        k2h = h * self.k2
        nx, nv = [], []
        for xh, vh, xi in zip(x_hat, v_hat, x):
            root, (n,) = implicit_step_columns(xp, [xh - xi + h * vh], 1.0, h * self.k1,
                                               h * k2h)
            nx.append(xi + root * root * n)
            nv.append(vh - k2h * n)
        return nv, (nx, nv)

    def __call__(self, x: np.ndarray, h: float) -> np.ndarray:
        v, self.state = self.advance(SCALAR, np.asarray(x, dtype=float).tolist(), self.state, h)
        return np.array(v, dtype=float)
