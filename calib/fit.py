"""The calibration fit: per-leg thresholds, per-device effective rates and scales.

A :class:`FitProblem` names the parameters (free or fixed, with the reason a fixed one is
fixed), maps every leg of a batch to its three values, and holds the objectives'
targets. :func:`solve` runs optimistix's Levenberg-Marquardt on the twin, annealing the
stance temperature from soft to hard and restarting from several thresholds (the
threshold cost is not convex), then reports standard errors from the Jacobian, which
parameters the data could not determine, and which thresholds sit at an edge of the cost
(:mod:`calib.edges`).

Parameters are fitted through a bounded, unconstrained reparameterisation
(:mod:`calib._bounded`),
``value = lo + (hi - lo) * sigmoid(logit((initial - lo) / (hi - lo)) + u)``, so a value
never leaves its physical range (:data:`BOUNDS`) and ``u = 0`` is the start; a value that
ends within 1 % of its range's edge is reported as having run to its bound.

The residual is an argument of :func:`solve` (and of the functions it calls):
``residual(u, args) -> r`` with ``args`` as :func:`residual_args` makes them, by default
:func:`residual_fn`; a caller that wants to count or time evaluations passes its own.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import optimistix as optx

from pipeline.errors import FitError

from ._bounded import dvalue_dz, logit_bounded
from ._jax import jnp
from .batch import Batch
from .edges import one_sided_edges
from .objectives import Targets
from .problem import (  # noqa: F401  (re-exported)
    BOUNDS,
    FitProblem,
    Param,
    _init_bounds,
    _values,
    full_u,
)
from .residual import (  # noqa: F401  (re-exported: the fit's residual and its helpers)
    Residual,
    _args,
    _jacobian_jit,
    _residual_fn,
    _residual_jit,
    compiled,
    jacobian_ahead,
    residual_args,
    residual_fn,
    wait_jacobian,
)

__all__ = [
    "Param",
    "FitProblem",
    "FitResult",
    "solve",
    "residual_fn",
    "residual_args",
    "compiled",
    "residual_vector",
    "logit_bounded",
    "DEFAULT_TEMPERATURES",
    "FALLBACK_TEMPERATURES",
    "SOLVER_NAME",
    "CONVERGED_GAIN",
    "gauss_newton_gain",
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

SOLVER_NAME = "optimistix.LevenbergMarquardt (rtol 1e-6, atol 1e-8)"


def lm_solver() -> optx.LevenbergMarquardt:
    """The fit's solver (named by :data:`SOLVER_NAME`)."""
    return optx.LevenbergMarquardt(rtol=1e-6, atol=1e-8)


FALLBACK_NAME = "optimistix.Dogleg (trust region) after a Levenberg-Marquardt failure"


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
    (:func:`calib.edges.one_sided_edges`, :class:`calib.edges.Edge`)."""

    def determined(self, i: int) -> tuple[float | None, str | None]:
        """``(se, None)`` where value ``i`` is exported as fitted, else ``(None, reason)``.

        A value is fitted when it was free, has a finite standard error and no reason
        against it (the solve's, or for a fixed value its parameter's own); ``reason`` is
        None only where a free value has neither a standard error nor a stated reason.
        """
        p = self.problem.params[i]
        reason = self.reasons[i] if p.free else (p.reason or self.reasons[i])
        se = self.se[i]
        if np.isfinite(se) and p.free and reason is None:
            return float(se), None
        return None, reason


def residual_vector(
    problem: FitProblem, u, temperature: float, *, residual: Residual = residual_fn
) -> np.ndarray:
    """``residual`` at parameters ``u`` (:func:`~calib.problem.full_u`: per parameter, or
    per free parameter) and a stance temperature (m/s^2), as numpy."""
    value, _ = compiled(residual)
    return np.asarray(value(full_u(problem, u), residual_args(problem, temperature)))


def _least_squares(u0, args, max_steps: int, residual: Residual = residual_fn):
    # Every start and temperature runs to the full stop. Starts that competed to a loose
    # stop (rtol 1e-2), and softer temperatures stopped at 1e-4, were tried and refused:
    # on a 60-wearer cohort they sent 4 fits into the spurious basin of tiny thresholds
    # (a threshold at its 0.05 bound) that the full stop avoids.
    solver = lm_solver()
    value, _ = compiled(residual)
    sol = optx.least_squares(residual, solver, u0, args, max_steps=max_steps, throw=False)
    ok = bool(sol.result == optx.RESULTS.successful)
    name = SOLVER_NAME
    if not ok:
        # a run that stopped at max_steps while lowering the cost is kept (the next
        # temperature continues from it); only a run that made no progress falls back
        r0 = np.asarray(value(u0, args))
        r1 = np.asarray(value(sol.value, args))
        if not (np.all(np.isfinite(r1)) and r1 @ r1 < r0 @ r0):
            sol2 = optx.least_squares(
                residual,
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
    max_continue: int = 4,
    residual: Residual = residual_fn,
    progress: Callable[[str], None] | None = None,
) -> FitResult:
    """Fit the free parameters; see the module docstring.

    Parameters
    ----------
    problem:
        What to fit.
    temperatures:
        Stance temperatures of the annealing (m/s^2), soft to hard; the result and its
        uncertainty are reported at the last.
    threshold_starts:
        Multiples of the thresholds' starts that compete at the first temperature.
    max_steps:
        The solver's step limit per start and temperature.
    max_continue:
        Further runs of ``max_steps`` at the hardest temperature, from where the last one
        stopped, while the result has not converged (:func:`convergence`): a warm start
        solved at the hardest temperature alone gets the step budget an annealing has.
    residual:
        ``residual(u, args) -> r``, ``args`` from :func:`residual_args`; every
        evaluation of the fit (solver, costs, Jacobian, edges) goes through it.
    progress:
        Called with a line after each start and each temperature (cost, steps, seconds).

    Raises
    ------
    FitError
        Where every parameter is fixed, or every start gives a non-finite cost.
    """
    n_free = int(problem.free.sum())
    if n_free == 0:
        raise FitError("nothing to fit: every parameter is fixed")
    # the solver's vector has an entry per parameter, the fixed ones masked: fits of one
    # problem that fix different values share the compiled solver
    free = problem.free
    is_thr = np.array([p.kind == "threshold" for p in problem.params]) & free
    u_zero = jnp.zeros(len(problem.params))
    # the Jacobian (standard errors, after the runs) compiles beside the solver
    jacobian_ahead(residual, u_zero, residual_args(problem, temperatures[-1]))
    r0 = residual_vector(problem, u_zero, temperatures[-1], residual=residual)
    cost_before = float(0.5 * r0 @ r0)
    best = None
    starts = threshold_starts if is_thr.any() else (1.0,)
    init, lo, hi = (np.asarray(a) for a in _init_bounds(problem))
    say = progress or (lambda line: None)
    for k, mult in enumerate(starts):  # the starts compete at the softest temperature ...
        t_start = time.perf_counter()
        target = np.clip(init * mult, lo + 1e-3 * (hi - lo), hi - 1e-3 * (hi - lo))
        u = jnp.asarray(
            np.where(is_thr, logit_bounded(target, lo, hi) - logit_bounded(init, lo, hi), 0.0)
        )
        sol, ok, name = _least_squares(
            u, residual_args(problem, temperatures[0]), max_steps, residual
        )
        r = residual_vector(problem, sol.value, temperatures[0], residual=residual)
        cost = float(0.5 * r @ r)
        say(
            f"start {k + 1}/{len(starts)}"
            + (f" (thresholds x {mult:g})" if is_thr.any() else "")
            + f" at {temperatures[0]:g} m/s^2: cost {cost_before:.4g} -> {cost:.4g} "
            f"({int(sol.stats['num_steps'])} steps, {time.perf_counter() - t_start:.0f} s)"
        )
        if np.isfinite(cost) and (best is None or cost < best[0]):
            best = (cost, sol.value, ok, int(sol.stats["num_steps"]), name)
    if best is None:
        raise FitError("every start of the fit gave a non-finite cost")
    _, u, ok_all, steps, name = best
    for T in temperatures[1:]:  # ... and the best one is annealed to the hard limit
        t_start = time.perf_counter()
        sol, ok, name = _least_squares(u, residual_args(problem, T), max_steps, residual)
        u = sol.value
        steps += int(sol.stats["num_steps"])
        ok_all &= ok
        if progress is not None:
            r = residual_vector(problem, u, T, residual=residual)
            say(
                f"annealed to {T:g} m/s^2: cost {float(0.5 * r @ r):.4g} "
                f"({int(sol.stats['num_steps'])} steps, {time.perf_counter() - t_start:.0f} s)"
            )
    args = residual_args(problem, temperatures[-1])
    value, jacobian = compiled(residual)
    wait_jacobian(residual, args)
    r = np.asarray(value(u, args))
    J = np.asarray(jacobian(u, args))[:, free]  # the fixed values' columns are zero
    gain = gauss_newton_gain(J, r)
    converged, msg = convergence(ok_all, gain)
    if not converged:
        converged, msg, u, r, J, gain = _try_the_step(
            value, jacobian, args, u, r, J, free, gain, msg
        )
    for _ in range(max_continue):  # the hardest temperature goes on while a step gains
        if converged:
            break
        t_start = time.perf_counter()
        sol, ok, name = _least_squares(u, args, max_steps, residual)
        u = sol.value
        steps += int(sol.stats["num_steps"])
        r = np.asarray(value(u, args))
        J = np.asarray(jacobian(u, args))[:, free]
        gain = gauss_newton_gain(J, r)
        converged, msg = convergence(ok, gain)  # the verdict of the run that ends here
        if not converged:
            converged, msg, u, r, J, gain = _try_the_step(
                value, jacobian, args, u, r, J, free, gain, msg
            )
        say(
            f"continued at {temperatures[-1]:g} m/s^2: cost {float(0.5 * r @ r):.4g}, a "
            f"Gauss-Newton step would gain {gain:.2g} ({int(sol.stats['num_steps'])} steps, "
            f"{time.perf_counter() - t_start:.0f} s)"
        )
    u = np.asarray(u)[free]
    cost = float(0.5 * r @ r)
    values, se, reasons = _uncertainty(problem, u, r, J)
    edges = one_sided_edges(
        problem,
        u=np.asarray(u),
        se=se,
        reasons=reasons,
        temperature=temperatures[-1],
        r=r,
        J=J,
        residual=residual,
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
        f"by {gain:.3g} of it ({gain:.3%}; converged means under {CONVERGED_GAIN:.0e})"
    )


#: Fractions of the Gauss-Newton step tried from a result that has not converged by the
#: linear prediction (:func:`_try_the_step`).
STEP_FRACTIONS = (1.0, 0.5, 0.25, 0.125)


#: Gauss-Newton steps :func:`_try_the_step` takes at most, each from the point the last
#: one reached.
STEP_TRIES = 5


def _try_the_step(value, jacobian, args, u, r, J, free, gain, msg):
    """A result that has not converged by the linear prediction (:func:`gauss_newton_gain`
    over :data:`CONVERGED_GAIN`) takes the Gauss-Newton step itself, at the fractions
    :data:`STEP_FRACTIONS`, in the residual the fit minimises (the hardest temperature).

    The hard-limit residual is not smooth everywhere (a stride's stance edge moves by
    whole samples), so a step the quadratic predicts to gain may gain nothing: where no
    fraction lowers the cost by more than :data:`CONVERGED_GAIN` of it, no step from the
    result does, and the fit has converged (said so, with both figures). Else the best
    point along the step is taken and judged there: converged where the prediction there
    is under :data:`CONVERGED_GAIN`, else its own step is tried, up to
    :data:`STEP_TRIES` steps (paper seed 101, a fold: one step left a prediction of
    1.05e-4 that was never tried, and the fit was called unconverged).
    Returns ``(converged, message, u, r, J, gain)``, ``gain`` the linear prediction at
    the point returned."""
    for _ in range(STEP_TRIES):
        done, msg, u, r, J, gain, moved = _one_step(value, jacobian, args, u, r, J, free, gain, msg)
        if done or not moved:
            break
    return done, msg, u, r, J, gain


def _one_step(value, jacobian, args, u, r, J, free, gain, msg):
    """One try of :func:`_try_the_step`: ``(converged, message, u, r, J, gain, moved)``."""
    cost = float(0.5 * r @ r)
    rr, _, col, U, sv, Vt = _live_svd(r, J)
    if not (np.isfinite(cost) and cost > 0 and sv.size and sv.max() > 0):
        return False, msg, u, r, J, gain, False
    keep = sv > 1e-6 * sv.max()
    step_n = -(Vt[keep].T @ ((U[:, keep].T @ rr) / sv[keep]))
    step = np.zeros(len(free))
    step[np.flatnonzero(free)] = step_n / np.where(col > 0, col, 1.0)
    best_cost, best_u = cost, None
    for frac in STEP_FRACTIONS:
        uu = jnp.asarray(np.asarray(u) + frac * step)
        r_try = np.asarray(value(uu, args))
        c = float(0.5 * r_try @ r_try)
        if np.isfinite(c) and c < best_cost:
            best_cost, best_u = c, uu
    realised = (cost - best_cost) / cost
    if realised <= CONVERGED_GAIN:
        parts = ", ".join(f"1/{round(1 / f)}" for f in STEP_FRACTIONS if f < 1)
        return (
            True,
            f"converged (a Gauss-Newton step was predicted to lower the cost by {gain:.2%};"
            f" taken, it and {parts} of it lower it by {max(realised, 0.0):.1e} of it"
            f" at most, under {CONVERGED_GAIN:.0e}: the residual is not smooth there)",
            u,
            r,
            J,
            gain,
            False,
        )
    r_new = np.asarray(value(best_u, args))
    J_new = np.asarray(jacobian(best_u, args))[:, free]
    gain_new = gauss_newton_gain(J_new, r_new)
    return (*convergence(False, gain_new), best_u, r_new, J_new, gain_new, True)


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
            se[i] = dvalue_dz(values[i], lo_all[i], hi_all[i]) * se_u[j]
    for k in np.flatnonzero(undetermined):
        reasons[free_idx[k]] = (
            "not determined by the data: the objectives' Jacobian has "
            "no independent direction for it"
        )
    if n <= p:
        # no residual is left to estimate the noise from (an exact fit, or fewer
        # residuals than values: the SVD above cannot see the missing directions)
        for k in range(p):
            reasons[free_idx[k]] = reasons[free_idx[k]] or (
                f"not determined by the data: {n} nonzero residual(s) for {p} fitted values"
            )
    for i in free_idx:
        if reasons[i] is None and np.isfinite(se[i]) and se[i] > 0.25 * abs(values[i]):
            reasons[i] = (
                f"not determined by the data: its standard error ({se[i]:.3g}) "
                "exceeds a quarter of its value"
            )
    return values, se, tuple(reasons)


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
