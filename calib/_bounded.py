"""The fit's bounded reparameterisation, written once.

A value ``v`` in its physical range ``(lo, hi)`` is fitted through an unconstrained
number ``z = logit((v - lo) / (hi - lo))``, and back through
``v = lo + (hi - lo) * sigmoid(z)``, so that no step of the solver can leave the range.
The fit's parameters ``u`` are shifts of ``z`` from the start (``u = 0`` is the start).

Each function works on numpy arrays (giving numpy results) and on JAX arrays, traced
ones included (giving JAX results), so the solver's residual, the start and step
arithmetic on the host, and the standard errors share one formula.
"""

from __future__ import annotations

import jax
import numpy as np

from ._jax import jnp

__all__ = ["FRACTION_CLIP", "logit_bounded", "sigmoid_bounded", "dvalue_dz"]

#: The fraction ``(v - lo) / (hi - lo)`` is kept within ``[FRACTION_CLIP, 1 - FRACTION_CLIP]``
#: before its logit, so a value at its bound maps to a finite number.
FRACTION_CLIP = 1e-9


def _is_jax(*xs) -> bool:
    return any(isinstance(x, jax.Array) for x in xs)


def logit_bounded(v, lo, hi):
    """``z = logit((v - lo) / (hi - lo))``, the fraction clipped to
    ``[FRACTION_CLIP, 1 - FRACTION_CLIP]``.

    Parameters
    ----------
    v, lo, hi:
        Values and their ranges, broadcastable (any unit, the same for the three).
    """
    if _is_jax(v, lo, hi):
        frac = jnp.clip((v - lo) / (hi - lo), FRACTION_CLIP, 1 - FRACTION_CLIP)
        return jnp.log(frac) - jnp.log1p(-frac)
    frac = np.clip(
        (np.asarray(v, float) - lo) / (np.asarray(hi, float) - lo),
        FRACTION_CLIP,
        1 - FRACTION_CLIP,
    )
    return np.log(frac) - np.log1p(-frac)


def sigmoid_bounded(z, lo, hi):
    """``v = lo + (hi - lo) * sigmoid(z)``: the inverse of :func:`logit_bounded` (within
    the clip), in the unit of ``lo`` and ``hi``."""
    if _is_jax(z, lo, hi):
        return lo + (hi - lo) * jax.nn.sigmoid(z)
    return lo + (hi - lo) / (1 + np.exp(-z))


def dvalue_dz(v, lo, hi):
    """``dv/dz = (v - lo) (hi - v) / (hi - lo)`` at the value ``v``: carries a standard
    error in ``z`` (or ``u``) to the value's unit."""
    return (v - lo) * (hi - v) / (hi - lo)
