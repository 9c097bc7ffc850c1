"""Where a fitted threshold sits at an edge of the cost: the cost 2 standard errors either
side of each determined threshold, against the fit's Gauss-Newton quadratic there
(:func:`one_sided_edges`, run by :func:`calib.fit.solve` at its result; :class:`Edge`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._bounded import logit_bounded
from ._jax import jnp
from .problem import FitProblem, Param, full_u
from .residual import Residual, compiled, residual_args, residual_fn

__all__ = ["ONE_SIDED_FACTOR", "Edge", "one_sided_edges"]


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
    residual: Residual = residual_fn,
) -> tuple[Edge, ...]:
    """For each free threshold with a standard error (and no reason against it), the cost
    at ``value +- 2 se`` with the other values held, against the Gauss-Newton quadratic of
    the Jacobian at ``u`` (the fit's parameters, per free parameter or per parameter;
    ``r`` and ``J`` there if known, ``J`` with a column per free parameter).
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
    args = residual_args(problem, temperature)
    value, jacobian = compiled(residual)
    u0 = np.asarray(u, float)
    if u0.shape != (free.size,):  # given per parameter: the free ones' entries
        u0 = u0[free]
    if r is None or J is None:
        r = np.asarray(value(full_u(problem, u0), args))
        J = np.asarray(jacobian(full_u(problem, u0), args))[:, free]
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
            rr = np.asarray(value(full_u(problem, uu), args))
            rise = float((0.5 * rr @ rr - cost) / cost)
            ends.append(
                (v, rise, float(g[j] * du / cost), float(0.5 * h[j] * du * du / cost), v != want)
            )
        (vb, rb, sb, cb, xb), (va, ra, sa, ca, xa) = ends
        out.append(Edge(p, float(values[i]), float(se[i]), vb, va, rb, ra, sb, sa, cb, ca, xb, xa))
    return tuple(out)
