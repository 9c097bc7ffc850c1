"""The fit's residual: the objectives' weighted residuals of the twin at a parameter
vector ``u`` (the free parameters in the bounded, unconstrained parameterisation), its
arguments for a problem at a stance temperature, and its compiled value and Jacobian.

Kept apart from :mod:`calib.fit` so that the checks made at a fit's result
(:mod:`calib.edges`) use the same residual without importing the solver.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import equinox as eqx
import jax

from ._jax import jnp
from .batch import leg_values
from .objectives import residuals, weight_vector
from .problem import FitProblem, _init_bounds, _values
from .twin import batch_differentiable


# The fit's weighted residuals (calib.objectives.residuals) at parameters u, one entry per
# parameter (the fixed ones masked by ``free``), with args from residual_args: the default
# residual of solve (public as residual_fn).
def _residual_fn(u, args):
    (data, targets, init, lo, hi, free, index, rate_idx, temperature, settings, weights) = args
    vals = _values(init, lo, hi, free, u)
    out = batch_differentiable(data, leg_values(vals, index), temperature, settings)
    return residuals(out, data.stride_mask, vals[rate_idx], targets, weights)


#: Residual functions take ``(u, args)``; ``args`` is :func:`residual_args`'s tuple.
Residual = Callable
residual_fn: Residual = _residual_fn


@functools.cache
def compiled(residual: Residual):
    """``(value, jacobian)``: ``residual`` and its forward-mode Jacobian, each jitted once
    per residual function (``filter_jit``: the settings in ``args`` are Python values,
    hence static)."""
    return eqx.filter_jit(residual), eqx.filter_jit(jax.jacfwd(residual))


def _args(problem: FitProblem, temperature: float):
    b = problem.batch
    init, lo, hi = _init_bounds(problem)
    return (
        b.data,
        jax.tree_util.tree_map(jnp.asarray, problem.targets),
        init,
        lo,
        hi,
        jnp.asarray(problem.free),
        jnp.asarray(problem.index),
        jnp.asarray(problem.rate_index),
        jnp.asarray(temperature),
        b.settings,
        jnp.asarray(weight_vector(problem.weights)),
    )


#: The ``args`` of a residual function for a problem at a stance temperature (m/s^2): the
#: batch's data, the targets, the parameters' starts and bounds, the index maps, the
#: temperature, the twin's settings and the objectives' weights.
residual_args = _args
_residual_jit, _jacobian_jit = compiled(residual_fn)  # the default's compiled pair
