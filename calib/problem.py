"""What a fit fits: its parameters (:class:`Param`, with their physical ranges
:data:`BOUNDS`), the problem (:class:`FitProblem`: parameters, each leg's index into
them, the twin's batch, the objectives' targets and weights), and the map from the
solver's unconstrained vector to physical values.

Parameters are fitted through a bounded, unconstrained reparameterisation
(:mod:`calib._bounded`), so a value never leaves its range and ``u = 0`` is the start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._bounded import logit_bounded, sigmoid_bounded
from ._jax import jnp
from .batch import Batch
from .objectives import Targets

__all__ = ["BOUNDS", "Param", "FitProblem", "full_u"]

#: Range of each kind of value, as (low, high); rates relative to the nominal rate.
BOUNDS = {
    "threshold": (0.05, 5.0),
    "fs": (0.97, 1.03),
    "scale": (0.8, 1.25),
    "pivot_radius": (0.1, 0.5),
}


@dataclass(frozen=True)
class Param:
    """One fitted (or fixed) value."""

    kind: str  # "threshold" | "fs" | "scale" | "pivot_radius"
    owner: str  # device id (fs, scale) or subject (threshold, pivot_radius)
    side: str  # side worn (devices), or leg ("left", "right", "both") for thresholds; "both"
    # for pivot radii
    init: float
    free: bool = True
    reason: str | None = None  # why it is fixed or undetermined
    nominal: float = 1.0  # rates: the nominal rate the bounds are relative to

    @property
    def bounds(self) -> tuple[float, float]:
        lo, hi = BOUNDS[self.kind]
        if self.kind == "fs":
            return lo * self.nominal, hi * self.nominal
        return lo, hi

    @property
    def name(self) -> str:
        unit = {
            "threshold": "stationary_threshold_m_s2",
            "fs": "fs_effective_hz",
            "scale": "scale",
            "pivot_radius": "pivot_radius_m",
        }[self.kind]
        return f"{self.owner}:{self.side}:{unit}"


@dataclass(frozen=True)
class FitProblem:
    params: tuple[Param, ...]
    index: np.ndarray  # (L, 3) into params: threshold, fs, scale of each leg; (L, 4) with
    # the pivot radius where it is fitted
    batch: Batch
    targets: Targets
    weights: dict[str, float]
    rate_index: np.ndarray  # (D,) params index of each rate in targets.fs_ts_*

    @property
    def free(self) -> np.ndarray:
        return np.array([p.free for p in self.params])

    def values(self, u) -> jnp.ndarray:
        """Physical values at ``u`` (:func:`full_u`: one entry per parameter, or per free
        one)."""
        init, lo, hi = _init_bounds(self)
        return _values(init, lo, hi, jnp.asarray(self.free), full_u(self, u))


def full_u(problem: FitProblem, u) -> jnp.ndarray:
    """The solver's vector, one entry per parameter (fixed ones ignored), from ``u`` given
    per parameter or per free parameter (in the parameters' order).

    The solver works on every parameter, the fixed ones masked (:func:`_values`), so that
    fits of one problem that fix different values share their compiled functions."""
    u = jnp.asarray(u)
    n = len(problem.params)
    if u.shape == (n,):
        return u
    free = np.flatnonzero(problem.free)
    if u.shape != (free.size,):
        raise ValueError(f"u has shape {u.shape}: expected ({n},) or ({free.size},)")
    return jnp.zeros(n, u.dtype).at[jnp.asarray(free)].set(u, unique_indices=True)


def _init_bounds(problem: FitProblem):
    init = np.array([p.init for p in problem.params])
    lo = np.array([p.bounds[0] for p in problem.params])
    hi = np.array([p.bounds[1] for p in problem.params])
    return jnp.asarray(init), jnp.asarray(lo), jnp.asarray(hi)


def _values(init, lo, hi, free, u):
    """Physical values: ``init`` where ``free`` (a mask, one entry per parameter) is
    False, the bounded map of ``u`` (one entry per parameter) where it is True; a fixed
    entry's ``u`` is ignored (its derivative is zero)."""
    z0 = logit_bounded(init, lo, hi)
    shift = jnp.where(free, u, 0.0)
    return jnp.where(free, sigmoid_bounded(z0 + shift, lo, hi), init)
