"""Counting the fit's evaluations: a copy of the fit's residual that reports each call
through a host callback, and :func:`counted`, which hands it to a run (the fit's
functions take their residual as an argument: nothing in :mod:`calib.fit` is patched).
"""

from __future__ import annotations

import functools
import time

#: Evaluations of the counting residual: (kind "f" or "J", cost 0.5|r|^2, temperature,
#: host time), appended by host callbacks as the compiled code runs.
_EVENTS: list[tuple[str, float, float, float]] = []


def _event_f(cost, temperature):
    _EVENTS.append(("f", float(cost), float(temperature), time.perf_counter()))


def _event_j(cost, temperature):
    _EVENTS.append(("J", float(cost), float(temperature), time.perf_counter()))


@functools.cache
def _counting_residual_fn():
    """A copy of :func:`calib.fit._residual_fn` that reports every evaluation through a
    host callback: ``f`` for a plain evaluation, ``J`` for a JVP-rule evaluation (a
    linearisation inside Levenberg-Marquardt, or a full Jacobian). Each JVP-rule evaluation
    runs :func:`calib.twin.leg_value_and_jacobian` once (one primal and two tangent
    passes per leg, whatever the number of directions pushed, the scale column being
    analytic), so it counts 3 forward passes; the value comes with it."""
    from functools import partial

    import jax

    from calib import fit as F
    from calib.batch import leg_values
    from calib.objectives import residuals
    from calib.twin import batch_differentiable

    def inner(data, thetas, fs, targets, temperature, settings, weights):
        out = batch_differentiable(data, thetas, temperature, settings)
        return residuals(out, data.stride_mask, fs, targets, weights)

    @partial(jax.custom_jvp, nondiff_argnums=(5,))
    def counted(data, thetas, fs, targets, temperature, settings, weights):
        r = inner(data, thetas, fs, targets, temperature, settings, weights)
        jax.debug.callback(_event_f, 0.5 * r @ r, temperature)
        return r

    @counted.defjvp
    def _(settings, primals, tangents):
        data, thetas, fs, targets, temperature, weights = primals
        r, dr = jax.jvp(
            lambda th, f: inner(data, th, f, targets, temperature, settings, weights),
            (thetas, fs),
            (tangents[1], tangents[2]),
        )
        jax.debug.callback(_event_j, 0.5 * r @ r, temperature)
        return r, dr

    def fn(u, args):
        (data, targets, init, lo, hi, free, index, rate_idx, temperature, settings, weights) = args
        vals = F._values(init, lo, hi, free, u)
        return counted(
            data, leg_values(vals, index), vals[rate_idx], targets, temperature, settings, weights
        )

    return fn


def first_hit(events, t0, target, temperature):
    """Forward-pass equivalents (counted: f = 1, J = 3; and with J weighted by
    ``events``' own ``ratio``) and seconds until the first evaluation at ``temperature``
    whose cost is within ``target``; None when none is."""
    nf = nj = 0
    for kind, cost, T, t in events:
        nf += kind == "f"
        nj += kind == "J"
        if abs(T - temperature) < 1e-12 and cost <= target:
            return nf, nj, t - t0
    return None


def counted(run):
    """``run(residual)`` with the counting residual; (result, events, start time)."""
    import jax

    fn = _counting_residual_fn()
    _EVENTS.clear()
    t0 = time.perf_counter()
    out = run(fn)
    jax.effects_barrier()
    return out, list(_EVENTS), t0
