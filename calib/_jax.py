"""JAX set-up shared by the twin: float64 on request, and the linear-recurrence helper the
stages are built on.

Stride lengths from double integration need float64, but importing this module does not
switch it on for the whole process: the entry points that fit (``gaitcal calibrate``,
``cohort``, ``demo``, :func:`calib.calibrate.calibrate`, :func:`calib.cohort.run_cohort`)
call :func:`enable_x64` first. Tracing the twin without it raises a
:class:`~pipeline.errors.FitError` that says so (see :func:`require_x64`), rather than
computing in float32.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from pipeline.errors import FitError


def enable_x64() -> None:
    """Switch JAX to float64 (``jax_enable_x64``) for this process; idempotent.

    Call it before the first JAX array is made: arrays made before keep their float32.
    """
    if not jax.config.jax_enable_x64:
        jax.config.update("jax_enable_x64", True)


def require_x64() -> None:
    """Refuse to trace the twin in float32.

    Raises
    ------
    FitError
        Where float64 is not on (no :func:`enable_x64`, nor ``JAX_ENABLE_X64=1``).
    """
    if jax.dtypes.canonicalize_dtype(jnp.float64) != jnp.dtype("float64"):
        raise FitError(
            "the JAX twin needs float64 and JAX is in float32 here: call "
            "calib._jax.enable_x64() before the first JAX array (or set JAX_ENABLE_X64=1)"
        )


def _scan(alpha, u, reverse: bool):
    def step(y, au):
        a, x = au
        y = a * y + x
        return y, y

    _, y = jax.lax.scan(
        step, jnp.zeros(u.shape[1:], u.dtype), (alpha, u), reverse=reverse, unroll=8
    )
    return y


@partial(jax.custom_jvp, nondiff_argnums=(2,))
def _recurrence(alpha, u, reverse: bool):
    return _scan(alpha, u, reverse)


@_recurrence.defjvp
def _recurrence_jvp(reverse, primals, tangents):
    # the tangent obeys the same recurrence: dy[t] = alpha[t] dy[t-1] + dalpha[t] y[t-1] + du[t]
    # (without symbolic_zeros, custom_jvp hands the rule instantiated zero tangents)
    alpha, u = primals
    d_alpha, d_u = tangents
    y = _recurrence(alpha, u, reverse)
    zero = jnp.zeros_like(y[:1])
    y_prev = jnp.concatenate([y[1:], zero]) if reverse else jnp.concatenate([zero, y[:-1]])
    return y, _recurrence(alpha, d_alpha * y_prev + d_u, reverse)


def linear_recurrence(alpha: jnp.ndarray, u: jnp.ndarray, reverse: bool = False) -> jnp.ndarray:
    """``y[t] = alpha[t] * y[t-1] + u[t]`` (``y[-1] = 0``), by a sequential scan.

    ``alpha`` broadcasts against ``u`` along axis 0; ``reverse`` runs from the end,
    ``y[t] = alpha[t] * y[t+1] + u[t]``. The JVP is the same recurrence on the tangents
    (a custom rule, some two times faster than JAX's derivative of the scan, when
    measured). A sequential scan, unrolled 8 steps, rather than a log-depth associative
    one: the same numbers and, on a CPU, the same run time, but a compile several times
    shorter on long legs; a two-level (blocked) scan ran slower.

    Raises
    ------
    FitError
        When traced without float64 (:func:`require_x64`).
    """
    require_x64()
    alpha = jnp.broadcast_to(alpha.reshape(alpha.shape + (1,) * (u.ndim - alpha.ndim)), u.shape)
    return _recurrence(alpha, u, reverse)
