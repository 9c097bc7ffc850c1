"""The calibration fit: per-leg thresholds, per-device effective rates and scales.

A :class:`FitProblem` names the parameters (free or fixed, with the reason a fixed one is
fixed), maps every leg of a batch to its three values, and holds the objectives'
targets. :func:`solve` runs optimistix's Levenberg-Marquardt on the twin, annealing the
stance temperature from soft to hard and restarting from several thresholds (the
threshold cost is not convex), then reports standard errors from the Jacobian and which
parameters the data could not determine.

Parameters are fitted through a bounded, unconstrained reparameterisation,
``value = lo + (hi - lo) * sigmoid(logit((initial - lo) / (hi - lo)) + u)``, so a value
never leaves its physical range (:data:`BOUNDS`) and ``u = 0`` is the start; a value that
ends within 1 % of its range's edge is reported as having run to its bound.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import equinox as eqx
import jax
import numpy as np
import optimistix as optx

from ._jax import jnp
from .batch import Batch, leg_values
from .objectives import Targets, residuals, weight_vector
from .twin import batch_differentiable

__all__ = [
    "Param",
    "FitProblem",
    "FitResult",
    "solve",
    "residual_vector",
    "DEFAULT_TEMPERATURES",
    "FALLBACK_TEMPERATURES",
    "SOLVER_NAME",
    "CONVERGED_GAIN",
    "gauss_newton_gain",
    "ONE_SIDED_FACTOR",
    "Edge",
    "one_sided_edges",
]

#: Stance temperatures (m/s^2) of the annealing, soft to hard; the last is the one at
#: which the result and its uncertainty are reported. At 0.05 a stance sample 0.4 m/s^2
#: below the threshold already has weight 0.9997; softer starts (0.2: weight 0.88) leak
#: velocity through every stance and open a spurious basin at tiny thresholds.
DEFAULT_TEMPERATURES = (0.05, 0.02, 0.005)
#: The annealing that :func:`calib.calibrate.calibrate` falls back on, once, when the
#: default ends with a value at its bound: it starts harder, so the starts compete nearer
#: the hard limit. Of 200 simulated cohort subjects, 7 ended at a bound with the default
#: and none of them with this one.
FALLBACK_TEMPERATURES = (0.02, 0.005)

#: A fit has converged when the solver's own test stopped it, or when a Gauss-Newton step
#: from its result, along the directions the data determine, would lower the cost by less
#: than this fraction of it (:func:`gauss_newton_gain`). The solver's own test (rtol 1e-6 on the step) rarely
#: stops it within its step limit, as it creeps along weakly determined thresholds whose
#: cost no longer changes. Measured at the end of full fits of 6 simulated problems: 1e-15
#: to 1.1e-6; of the same fits stopped after 3 or 8 steps per solve: 9.7e-4 to 2.1e-2.
CONVERGED_GAIN = 1e-4

#: Range of each kind of value, as (low, high); rates relative to the nominal rate.
BOUNDS = {
    "threshold": (0.05, 5.0),
    "fs": (0.97, 1.03),
    "scale": (0.8, 1.25),
    "pivot_radius": (0.1, 0.5),
}
SOLVER_NAME = "optimistix.LevenbergMarquardt (rtol 1e-6, atol 1e-8)"


def lm_solver() -> optx.LevenbergMarquardt:
    """The fit's solver (named by :data:`SOLVER_NAME`)."""
    return optx.LevenbergMarquardt(rtol=1e-6, atol=1e-8)


FALLBACK_NAME = "optimistix.Dogleg (trust region) after a Levenberg-Marquardt failure"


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
    leg_mask: np.ndarray = field(default=None)  # (L,) bool: real legs (not padding)

    @property
    def free(self) -> np.ndarray:
        return np.array([p.free for p in self.params])

    def values(self, u) -> jnp.ndarray:
        init, lo, hi = _init_bounds(self)
        return _values(init, lo, hi, jnp.asarray(np.flatnonzero(self.free)), jnp.asarray(u))


@dataclass(frozen=True)
class FitResult:
    problem: FitProblem
    values: np.ndarray  # physical value of every param
    se: np.ndarray  # standard error (nan where not determined or fixed)
    reasons: tuple[str | None, ...]  # why a value has no standard error
    cost_before: float
    cost_after: float
    n_residuals: int
    converged: bool
    steps: int
    temperature: float
    message: str
    solver: str = SOLVER_NAME
    starts: tuple[float, ...] = ()
    gain: float = float("nan")
    """What a Gauss-Newton step from the result would still take off the cost, as a
    fraction of it (:func:`gauss_newton_gain`)."""
    edges: tuple = ()
    """The cost 2 standard errors either side of each determined threshold at the result
    (:func:`one_sided_edges`, :class:`Edge`)."""


def _init_bounds(problem: FitProblem):
    init = np.array([p.init for p in problem.params])
    lo = np.array([p.bounds[0] for p in problem.params])
    hi = np.array([p.bounds[1] for p in problem.params])
    return jnp.asarray(init), jnp.asarray(lo), jnp.asarray(hi)


def logit_bounded(v, lo, hi):
    """``logit((v - lo) / (hi - lo))``, with the fraction kept within ``[1e-9, 1 - 1e-9]``
    as in :func:`_values`, so that a value at its bound maps to a finite number."""
    frac = np.clip((np.asarray(v, float) - lo) / (np.asarray(hi, float) - lo), 1e-9, 1 - 1e-9)
    return np.log(frac) - np.log1p(-frac)


def _values(init, lo, hi, free_idx, u):
    """Physical values: ``init`` for fixed entries, the bounded map of ``u`` for free ones."""
    frac = jnp.clip((init - lo) / (hi - lo), 1e-9, 1 - 1e-9)
    z0 = jnp.log(frac) - jnp.log1p(-frac)
    shift = jnp.zeros_like(init).at[free_idx].set(u, unique_indices=True)
    free = jnp.zeros(init.shape, bool).at[free_idx].set(True, unique_indices=True)
    return jnp.where(free, lo + (hi - lo) * jax.nn.sigmoid(z0 + shift), init)


def _residual_fn(u, args):
    (data, targets, init, lo, hi, free_idx, index, rate_idx, temperature, settings, weights) = args
    vals = _values(init, lo, hi, free_idx, u)
    out = batch_differentiable(data, leg_values(vals, index), temperature, settings)
    return residuals(out, data.stride_mask, vals[rate_idx], targets, weights)


def _args(problem: FitProblem, temperature: float):
    b = problem.batch
    init, lo, hi = _init_bounds(problem)
    return (
        b.data,
        jax.tree_util.tree_map(jnp.asarray, problem.targets),
        init,
        lo,
        hi,
        jnp.asarray(np.flatnonzero(problem.free)),
        jnp.asarray(problem.index),
        jnp.asarray(problem.rate_index),
        jnp.asarray(temperature),
        b.settings,
        jnp.asarray(weight_vector(problem.weights)),
    )


# filter_jit: the settings in ``args`` are Python values, hence static
_residual_jit = eqx.filter_jit(_residual_fn)
_jacobian_jit = eqx.filter_jit(jax.jacfwd(_residual_fn))


def residual_vector(problem: FitProblem, u, temperature: float) -> np.ndarray:
    return np.asarray(_residual_jit(jnp.asarray(u), _args(problem, temperature)))


def _least_squares(u0, args, max_steps: int):
    # Every start and temperature runs to the full stop. Starts that competed to a loose
    # stop (rtol 1e-2), and softer temperatures stopped at 1e-4, were tried and refused:
    # on a 60-wearer cohort they sent 4 fits into the spurious basin of tiny thresholds
    # (a threshold at its 0.05 bound) that the full stop avoids.
    solver = lm_solver()
    sol = optx.least_squares(_residual_fn, solver, u0, args, max_steps=max_steps, throw=False)
    ok = bool(sol.result == optx.RESULTS.successful)
    name = SOLVER_NAME
    if not ok:
        # a run that stopped at max_steps while lowering the cost is kept (the next
        # temperature continues from it); only a run that made no progress falls back
        r0 = np.asarray(_residual_jit(u0, args))
        r1 = np.asarray(_residual_jit(sol.value, args))
        if not (np.all(np.isfinite(r1)) and r1 @ r1 < r0 @ r0):
            sol2 = optx.least_squares(
                _residual_fn,
                optx.Dogleg(rtol=1e-6, atol=1e-8),
                u0,
                args,
                max_steps=max_steps,
                throw=False,
            )
            if bool(sol2.result == optx.RESULTS.successful):
                sol, ok, name = sol2, True, FALLBACK_NAME
    return sol, ok, name


def solve(
    problem: FitProblem,
    *,
    temperatures: tuple[float, ...] = DEFAULT_TEMPERATURES,
    threshold_starts: tuple[float, ...] = (1.0, 0.6, 1.6),
    max_steps: int = 40,
) -> FitResult:
    """Fit the free parameters; see the module docstring."""
    n_free = int(problem.free.sum())
    if n_free == 0:
        raise ValueError("nothing to fit: every parameter is fixed")
    kinds = [p.kind for p in problem.params if p.free]
    is_thr = np.array([k == "threshold" for k in kinds])
    u_zero = jnp.zeros(n_free)
    r0 = residual_vector(problem, u_zero, temperatures[-1])
    cost_before = float(0.5 * r0 @ r0)
    best = None
    starts = threshold_starts if is_thr.any() else (1.0,)
    init, lo, hi = (np.asarray(a)[problem.free] for a in _init_bounds(problem))
    for mult in starts:  # the starts compete at the softest temperature ...
        target = np.clip(init * mult, lo + 1e-3 * (hi - lo), hi - 1e-3 * (hi - lo))
        u = jnp.asarray(
            np.where(is_thr, logit_bounded(target, lo, hi) - logit_bounded(init, lo, hi), 0.0)
        )
        sol, ok, name = _least_squares(u, _args(problem, temperatures[0]), max_steps)
        r = residual_vector(problem, sol.value, temperatures[0])
        cost = float(0.5 * r @ r)
        if np.isfinite(cost) and (best is None or cost < best[0]):
            best = (cost, sol.value, ok, int(sol.stats["num_steps"]), name)
    if best is None:
        raise FloatingPointError("every start of the fit gave a non-finite cost")
    _, u, ok_all, steps, name = best
    for T in temperatures[1:]:  # ... and the best one is annealed to the hard limit
        sol, ok, name = _least_squares(u, _args(problem, T), max_steps)
        u = sol.value
        steps += int(sol.stats["num_steps"])
        ok_all &= ok
    args = _args(problem, temperatures[-1])
    r = np.asarray(_residual_jit(u, args))
    J = np.asarray(_jacobian_jit(u, args))
    cost = float(0.5 * r @ r)
    gain = gauss_newton_gain(J, r)
    converged, msg = convergence(ok_all, gain)
    values, se, reasons = _uncertainty(problem, u, r, J)
    edges = one_sided_edges(
        problem, u=np.asarray(u), se=se, reasons=reasons, temperature=temperatures[-1], r=r, J=J
    )
    n_res = int(np.count_nonzero(r))
    solver_name = name
    return FitResult(
        problem,
        values,
        se,
        reasons,
        cost_before,
        cost,
        n_res,
        converged,
        steps,
        temperatures[-1],
        msg,
        solver_name,
        tuple(starts),
        gain,
        edges,
    )


def convergence(solver_ok: bool, gain: float) -> tuple[bool, str]:
    """Whether a fit converged, and the message that says why (see
    :data:`CONVERGED_GAIN`)."""
    if solver_ok:
        return True, "converged"
    if gain <= CONVERGED_GAIN:
        return True, (
            f"converged (a Gauss-Newton step would lower the cost by {gain:.1e} of it; the"
            " solver stopped at its step limit)"
        )
    return False, (
        f"did not converge: a Gauss-Newton step from the result would still lower the cost "
        f"by {gain:.2%} (converged means under {CONVERGED_GAIN:.0e} of it)"
    )


def gauss_newton_gain(J: np.ndarray, r: np.ndarray) -> float:
    """``0.5 |P r|^2 / 0.5 |r|^2``, with ``P`` the projection onto the span of the
    Jacobian's columns that the data determine (singular values above 1e-6 of the largest,
    columns normalised, as :func:`_uncertainty`): the fraction of the cost a full
    Gauss-Newton step would remove if the residuals were linear. 0 at a stationary point;
    the padding's zero residuals are left out."""
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
        return float("inf")
    r, J, _, U, sv, _ = _live_svd(r, J)
    if r.size == 0 or J.size == 0:
        return 0.0
    keep = sv > 1e-6 * sv.max() if sv.size and sv.max() > 0 else np.zeros(sv.size, bool)
    proj = U[:, keep].T @ r
    return float(proj @ proj / (r @ r))


def _live_svd(r: np.ndarray, J: np.ndarray):
    """The residuals and Jacobian rows that are not padding (``r != 0``), the Jacobian's
    column norms, and the SVD ``U, sv, Vt`` of the Jacobian with normalised columns."""
    live = np.abs(r) > 0
    r, J = r[live], J[live]
    col = np.linalg.norm(J, axis=0)
    if J.size == 0:
        return r, J, col, np.zeros((r.size, 0)), np.zeros(0), np.zeros((0, J.shape[1]))
    U, sv, Vt = np.linalg.svd(J / np.where(col > 0, col, 1.0), full_matrices=False)
    return r, J, col, U, sv, Vt


def _uncertainty(problem: FitProblem, u, r: np.ndarray, J: np.ndarray):
    """Standard errors ``s^2 (J^T J)^-1`` in ``u`` (relative), carried to the values; a
    parameter whose direction the Jacobian cannot resolve is reported as undetermined.
    ``r`` and ``J`` are the residuals and their Jacobian at ``u``."""
    r, J, col, _, sv, Vt = _live_svd(r, J)
    n, p = J.shape
    values = np.asarray(problem.values(u))
    se = np.full(len(problem.params), np.nan)
    reasons: list[str | None] = [q.reason for q in problem.params]
    free_idx = np.flatnonzero(problem.free)
    dof = max(n - p, 1)
    s2 = float(r @ r) / dof
    weak = sv < 1e-6 * sv.max() if sv.size else np.zeros(0, bool)
    undetermined = np.zeros(p, bool)
    undetermined |= col < 1e-12
    for k in np.flatnonzero(weak):
        undetermined |= np.abs(Vt[k]) > 0.1
    good = ~undetermined
    if good.any():
        Jg = J[:, good]
        cov = s2 * np.linalg.pinv(Jg.T @ Jg)
        se_u = np.sqrt(np.clip(np.diag(cov), 0, None))
        lo_all = np.array([q.bounds[0] for q in problem.params])
        hi_all = np.array([q.bounds[1] for q in problem.params])
        for j, k in enumerate(np.flatnonzero(good)):
            i = free_idx[k]
            dv_du = (values[i] - lo_all[i]) * (hi_all[i] - values[i]) / (hi_all[i] - lo_all[i])
            se[i] = dv_du * se_u[j]
    for k in np.flatnonzero(undetermined):
        reasons[free_idx[k]] = (
            "not determined by the data: the objectives' Jacobian has "
            "no independent direction for it"
        )
    for i in free_idx:
        if reasons[i] is None and np.isfinite(se[i]) and se[i] > 0.25 * abs(values[i]):
            reasons[i] = (
                f"not determined by the data: its standard error ({se[i]:.3g}) "
                "exceeds a quarter of its value"
            )
    return values, se, tuple(reasons)


#: A determined threshold is reported as sitting at an edge when, 2 standard errors to one
#: side of it (the other values held), the cost rises by more than this many times the
#: curvature term of the fit's Gauss-Newton quadratic there (``0.5 J^T J du^2`` in the fit's
#: parameters; the gradient term is taken off the rise, so a point that is not exactly the
#: minimum is judged on its curvature alone). Measured at the fits of the fit bench's
#: problem (paper foot pair, seeds 0-3): the hemiparetic wearer's right threshold rises 11
#: to 47 times that 2 SE above it and 0.05 to 0.10 times 2 SE below; the tests' healthy pair,
#: whose cost is flatter than the quadratic, 0.03 to 0.24 times.
ONE_SIDED_FACTOR = 5.0


@dataclass(frozen=True)
class Edge:
    """The cost 2 standard errors either side of a fitted threshold, the others held.

    Rises are the cost there minus the fit's, as a fraction of the fit's cost; ``slope_*``
    and ``curvature_*`` are the gradient and curvature terms of the Gauss-Newton quadratic
    in the same units. A side whose value was clipped to a bound is not judged."""

    param: Param
    value: float
    se: float
    below: float  # value - 2 se, within the bounds
    above: float  # value + 2 se
    rise_below: float
    rise_above: float
    slope_below: float
    slope_above: float
    curvature_below: float
    curvature_above: float
    clipped_below: bool = False
    clipped_above: bool = False

    def _ratio(self, side: str) -> float:
        if getattr(self, f"clipped_{side}"):
            return 0.0
        rise = getattr(self, f"rise_{side}")
        if not np.isfinite(rise):
            return float("inf")
        curv = getattr(self, f"curvature_{side}")
        excess = rise - getattr(self, f"slope_{side}")
        return excess / curv if curv > 0 else (float("inf") if excess > 0 else 0.0)

    @property
    def steep_side(self) -> str | None:
        """ "above" or "below" where the rise, less the quadratic's gradient term, is more
        than :data:`ONE_SIDED_FACTOR` times its curvature term (the steeper side), else
        None."""
        ratios = {side: self._ratio(side) for side in ("above", "below")}
        side = "above" if ratios["above"] >= ratios["below"] else "below"
        return side if ratios[side] > ONE_SIDED_FACTOR else None

    def verdict(self) -> str:
        """:meth:`note` where the threshold sits at an edge, else a line saying it does not."""
        return self.note() if self.steep_side else f"{self.param.name}: no edge within 2 SE"

    def note(self) -> str:
        side = self.steep_side or "above"
        other = "below" if side == "above" else "above"

        def at(s):
            v = getattr(self, s)
            return f"{v:.4g}, its bound" if getattr(self, f"clipped_{s}") else f"{v:.4g}"

        def rise(s):
            r = getattr(self, f"rise_{s}")
            return f"by {r:.1%}" if np.isfinite(r) else "to a non-finite value"

        quad = getattr(self, f"slope_{side}") + getattr(self, f"curvature_{side}")
        p = self.param
        return (
            f"{p.kind} of {p.owner} ({p.side}) {self.value:.4g} +- {self.se:.2g} sits at an "
            f"edge of the cost: 2 SE {side} ({at(side)}) the cost rises {rise(side)}, 2 SE "
            f"{other} ({at(other)}) {rise(other)}, where the fit's Gauss-Newton quadratic "
            f"rises by {quad:.1%}; the standard error is not an interval there, and a "
            f"recording that moves differently from the fitting trials may cross the edge"
        )


def one_sided_edges(
    problem: FitProblem,
    *,
    u,
    se: np.ndarray,
    reasons,
    temperature: float,
    r: np.ndarray | None = None,
    J: np.ndarray | None = None,
) -> tuple[Edge, ...]:
    """For each free threshold with a standard error (and no reason against it), the cost
    at ``value +- 2 se`` with the other values held, against the Gauss-Newton quadratic of
    the Jacobian at ``u`` (the fit's parameters; ``r`` and ``J`` there if known).
    :func:`solve` runs it at its result, whose standard errors come from the same ``J``;
    at another point the local curvature of the hard-limit cost says little, so the check
    means nothing there. Costs two residuals per such threshold (and the Jacobian if not
    given), all of the compiled fit's shapes."""
    free = np.flatnonzero(problem.free)
    values = np.asarray(problem.values(jnp.asarray(u)))
    todo = [
        (j, i)
        for j, i in enumerate(free)
        if problem.params[i].kind == "threshold" and np.isfinite(se[i]) and reasons[i] is None
    ]
    if not todo:
        return ()
    args = _args(problem, temperature)
    u0 = np.asarray(u, float)
    if r is None or J is None:
        r = np.asarray(_residual_jit(jnp.asarray(u0), args))
        J = np.asarray(_jacobian_jit(jnp.asarray(u0), args))
    cost = float(0.5 * r @ r)
    if not (np.isfinite(cost) and cost > 0 and np.all(np.isfinite(J))):
        return ()
    g, h = J.T @ r, np.sum(J * J, axis=0)
    out = []
    for j, i in todo:
        p = problem.params[i]
        lo, hi = p.bounds
        z0 = logit_bounded(values[i], lo, hi)
        ends = []
        for sign in (-1.0, 1.0):
            want = values[i] + 2.0 * sign * se[i]
            v = float(np.clip(want, lo, hi))
            du = float(logit_bounded(v, lo, hi) - z0)
            uu = u0.copy()
            uu[j] += du
            rr = np.asarray(_residual_jit(jnp.asarray(uu), args))
            rise = float((0.5 * rr @ rr - cost) / cost)
            ends.append(
                (v, rise, float(g[j] * du / cost), float(0.5 * h[j] * du * du / cost), v != want)
            )
        (vb, rb, sb, cb, xb), (va, ra, sa, ca, xa) = ends
        out.append(Edge(p, float(values[i]), float(se[i]), vb, va, rb, ra, sb, sa, cb, ca, xb, xa))
    return tuple(out)


def with_init(
    problem: FitProblem,
    values: np.ndarray,
    batch: Batch | None = None,
    targets: Targets | None = None,
) -> FitProblem:
    """The same problem started from ``values`` (and, after a rebuild, a new batch)."""
    params = tuple(replace(p, init=float(v)) for p, v in zip(problem.params, values, strict=True))
    return replace(
        problem,
        params=params,
        batch=batch or problem.batch,
        targets=targets if targets is not None else problem.targets,
    )
