"""What the controller does with numbers that are not finite: one rule on columns, for every
engine and the controller node.

A sample whose state, reference or disturbance estimate has a non-finite entry is not used:
the last command is held, the laws' and differentiators' states are kept (a NaN in them would
stay there for good), the sample is flagged ``non_finite_input`` with every other flag off, and
R_1d, Ω_1d are 0. The law's result for that sample is discarded (on floats the law runs on
zeros instead, so that no function of :mod:`math` meets an infinity). A command the law
computes non-finite holds the last one too (its ``non_finite_command`` guard, in
``BacksteppingController``); the node never sends a non-finite command (:func:`any_nonfinite`).

Written on columns (:mod:`heli_sim.numerics.columns`), like the law: floats for
``BacksteppingController.compute`` (the Python loop, ``ControlStep`` and the node), (N,) arrays
for the batch, symbols for the compiled loop, which traces it together with the law.
"""

from __future__ import annotations


def any_nonfinite(xp, values):
    """True where an entry of ``values`` (columns) is not finite."""
    bad = xp.nonfinite(values[0])
    for v in values[1:]:
        bad = bad | xp.nonfinite(v)
    return bad


def held(xp, bad, new, old):
    """``new`` where not ``bad``, else ``old``, leaf by leaf of a state tree; a part ``old``
    does not have yet (None, before the law's first sample) is ``new``'s."""
    if old is None:
        return new
    if isinstance(new, (list, tuple)):
        return type(new)(held(xp, bad, n, o) for n, o in zip(new, old))
    return xp.where(bad, old, new)


def guarded_step_columns(xp, controller, c, state, x, ref, d_hat, u_prev):
    """``controller.compute_columns(xp, c, state, x, ref, d_hat, u_prev)`` under the rule above:
    (u, state', [(flag name, flag)], R_1d, Ω_1d), ``non_finite_input`` the first flag."""
    bad = any_nonfinite(xp, [*x, *ref, *d_hat])
    # On floats, math raises on an infinity: a bad sample runs the law on zeros. On arrays and
    # in the compiled loop a non-finite entry only makes the discarded result non-finite, so
    # the inputs go in as they are (thirty selects fewer per step in the compiled loop).
    if bad is True:
        x, ref, d_hat = ([0.0 for _ in vs] for vs in (x, ref, d_hat))
    u, state2, flags, r1d, om1d = controller.compute_columns(xp, c, state, x, ref, d_hat,
                                                             u_prev)
    if bad is False:
        return u, state2, [("non_finite_input", False), *flags], r1d, om1d
    return (held(xp, bad, u, u_prev), held(xp, bad, state2, state),
            [("non_finite_input", bad)] + [(n, xp.where(bad, False, f)) for n, f in flags],
            [xp.where(bad, 0.0, v) for v in r1d], [xp.where(bad, 0.0, v) for v in om1d])
