"""JAX set-up shared by the twin: float64 on request, and the linear-recurrence helper the
stages are built on.

Stride lengths from double integration need float64, but importing this module does not
switch it on for the whole process: the entry points that fit (``gaitcal calibrate``,
``cohort``, ``demo``, :func:`calib.calibrate.calibrate`, :func:`calib.cohort.run_cohort`)
call :func:`enable_x64` first. Tracing the twin without it raises a
:class:`~pipeline.errors.FitError` that says so (see :func:`require_x64`), rather than
computing in float32.

Compiled functions are kept on disk between processes (JAX's persistent compilation
cache, :func:`enable_compilation_cache`, switched on by :func:`enable_x64`): the first
calibration on a machine compiles the twin and the solver, later processes load them.
``GAITCAL_JAX_CACHE`` names the folder (default ``$XDG_CACHE_HOME/gaitcal/jax``, else
``~/.cache/gaitcal/jax``); ``GAITCAL_JAX_CACHE=off`` turns it off. ``JAX_COMPILATION_CACHE_DIR``,
where set, is JAX's own and is left alone.
"""

from __future__ import annotations

import os
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp

from pipeline.errors import FitError


def enable_x64() -> None:
    """Switch JAX to float64 (``jax_enable_x64``) for this process, and the persistent
    compilation cache on (:func:`enable_compilation_cache`); idempotent.

    Call it before the first JAX array is made: arrays made before keep their float32.
    """
    if not jax.config.jax_enable_x64:
        jax.config.update("jax_enable_x64", True)
    enable_compilation_cache()


def compilation_cache_dir() -> Path | None:
    """The folder of the persistent compilation cache (see the module docstring); None
    where it is turned off."""
    name = os.environ.get("GAITCAL_JAX_CACHE", "")
    if name.strip().lower() in ("off", "0", "no", "false", "none"):
        return None
    if name:
        return Path(name).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "gaitcal" / "jax"


def enable_compilation_cache() -> None:
    """Keep compiled functions on disk (JAX's persistent compilation cache) in
    :func:`compilation_cache_dir`, unless JAX's own ``JAX_COMPILATION_CACHE_DIR`` or an
    earlier call set one; idempotent. A folder that cannot be made leaves it off."""
    if jax.config.jax_compilation_cache_dir or os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return
    folder = compilation_cache_dir()
    if folder is None:
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    jax.config.update("jax_compilation_cache_dir", str(folder))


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


#: How many steps of the twin's sequential scans (the recurrences, the AHRS, the strapdown)
#: XLA unrolls. Measured with ``python benchmarks/run.py twin`` (paper preset, 24 legs,
#: one XLA thread, 2026-12-24): the Jacobian compiles in 3.9, 3.2, 4.9 and 6.1 s and runs
#: in 113, 66, 73 and 93 ms at 1, 2, 4 and 8 steps; the demo's pair calibrates cold in
#: 42, 39, 48 and 48 s (one run each; 8 steps was the earlier choice).
SCAN_UNROLL = 2


def _scan(alpha, u, reverse: bool):
    def step(y, au):
        a, x = au
        y = a * y + x
        return y, y

    _, y = jax.lax.scan(
        step, jnp.zeros(u.shape[1:], u.dtype), (alpha, u), reverse=reverse, unroll=SCAN_UNROLL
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
    measured). A sequential scan, unrolled :data:`SCAN_UNROLL` steps, rather than a log-depth
    associative one: the same numbers and, on a CPU, the same run time, but a compile several times
    shorter on long legs; a two-level (blocked) scan ran slower.

    Raises
    ------
    FitError
        When traced without float64 (:func:`require_x64`).
    """
    require_x64()
    alpha = jnp.broadcast_to(alpha.reshape(alpha.shape + (1,) * (u.ndim - alpha.ndim)), u.shape)
    return _recurrence(alpha, u, reverse)
