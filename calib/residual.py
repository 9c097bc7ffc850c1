"""The fit's residual: the objectives' weighted residuals of the twin at a parameter
vector ``u`` (the free parameters in the bounded, unconstrained parameterisation), its
arguments for a problem at a stance temperature, and its compiled value and Jacobian.

Kept apart from :mod:`calib.fit` so that the checks made at a fit's result
(:mod:`calib.edges`) use the same residual without importing the solver.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from concurrent.futures import Future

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


#: The background compiles started by :func:`jacobian_ahead`, by residual and the shapes of
#: their arguments (a process compiles each once).
_AHEAD: dict[tuple, Future] = {}
_AHEAD_LOCK = threading.Lock()


def _shape_key(residual: Residual, args) -> tuple:
    leaves, tree = jax.tree_util.tree_flatten(args)
    shapes = tuple(
        (tuple(a.shape), str(a.dtype)) if hasattr(a, "shape") else ("static", a) for a in leaves
    )
    return residual, str(tree), shapes


def in_background(fn: Callable, *args) -> Future:
    """``fn(*args)`` in a daemon thread; the future holds its result or its exception.

    For compiles that can run beside others: XLA compiles one function on one core, and
    a cold fit's long compiles (the twin's stride lengths, the solver, the Jacobian) do
    not depend on each other's results."""
    fut: Future = Future()

    def run():
        try:
            fut.set_result(fn(*args))
        except BaseException as exc:  # handed to the thread that waits for it
            fut.set_exception(exc)

    threading.Thread(target=run, name="gaitcal-compile", daemon=True).start()
    return fut


def jacobian_ahead(residual: Residual, u, args) -> Future:
    """Compile (by evaluating it once) ``residual``'s Jacobian at ``(u, args)`` in a
    background thread (:func:`in_background`), once per residual and argument shapes;
    the future is done when the compiled function is in the jit's cache.

    The Jacobian is first needed after the solver's runs (for the standard errors); its
    compile is one of the cold fit's long ones (13 s, beside the solver's 14 s and the
    twin's 4-5 s, on the demo's pair on two cores): started with the fit, it runs beside
    the solver's compile instead of after the runs. A failure is raised where the
    Jacobian is waited for (:func:`wait_jacobian`)."""
    key = _shape_key(residual, args)
    with _AHEAD_LOCK:
        fut = _AHEAD.get(key)
        if fut is None:
            _, jacobian = compiled(residual)

            def evaluate() -> None:
                jax.block_until_ready(jacobian(u, args))

            fut = _AHEAD[key] = in_background(evaluate)
    return fut


def wait_jacobian(residual: Residual, args) -> None:
    """Wait for a background compile of ``residual``'s Jacobian at these argument shapes
    (:func:`jacobian_ahead`), if one was started; re-raises its failure."""
    fut = _AHEAD.get(_shape_key(residual, args))
    if fut is not None:
        fut.result()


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
