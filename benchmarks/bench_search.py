"""Derivative-free searches on a cost, stopped at targets: what the gradient fit is
measured against in the ``fit`` section."""

from __future__ import annotations

import time

import numpy as np


class _Reached(Exception):
    """Raised inside a derivative-free search's objective once the target cost is reached."""


def search(cost, x0, targets, method, budget, **kw):
    """Nelder-Mead (``method="nm"``, on ``u``) or Optuna TPE (``"tpe"``, on the values'
    bounds), stopped at the last (tightest) of ``targets`` or at the budget. Returns
    ({target: (evaluations, seconds) of the first evaluation within it}, evaluations,
    seconds, best cost)."""
    from scipy.optimize import minimize

    state = {"n": 0, "best": np.inf, "hits": {}}
    t0 = time.perf_counter()

    def f(x):
        c = cost(x)
        state["n"] += 1
        state["best"] = min(state["best"], c)
        for tg in targets:
            if c <= tg and tg not in state["hits"]:
                state["hits"][tg] = (state["n"], time.perf_counter() - t0)
        if len(state["hits"]) == len(targets):
            raise _Reached
        return c

    try:
        if method == "nm":
            minimize(
                f,
                x0,
                method="Nelder-Mead",
                options=dict(
                    maxfev=budget,
                    maxiter=budget,
                    xatol=1e-12,
                    fatol=1e-12,
                    initial_simplex=np.vstack([x0, x0 + kw["step"] * np.eye(x0.size)]),
                ),
            )
        elif method == "tpe":
            import optuna

            optuna.logging.set_verbosity(optuna.logging.WARNING)
            study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=0))
            study.enqueue_trial({f"p{i}": float(v) for i, v in enumerate(x0)})
            space = kw["space"]

            def objective(trial):
                x = np.array(
                    [
                        trial.suggest_float(f"p{i}", lo, hi, log=log)
                        for i, (lo, hi, log) in enumerate(space)
                    ]
                )
                return f(x)

            study.optimize(objective, n_trials=budget)
        else:  # random search over the same space
            rng = np.random.default_rng(0)
            f(x0)
            for _ in range(budget - 1):
                f(
                    np.array(
                        [
                            np.exp(rng.uniform(np.log(lo), np.log(hi)))
                            if log
                            else rng.uniform(lo, hi)
                            for lo, hi, log in kw["space"]
                        ]
                    )
                )
    except _Reached:
        pass
    return state["hits"], state["n"], time.perf_counter() - t0, state["best"]


def nm_default(cost, x0, target, budget):
    """scipy's Nelder-Mead with its default options (its own stopping rule): (evaluations
    to ``target`` or None, evaluations, final cost)."""
    from scipy.optimize import minimize

    state = {"n": 0, "hit": None}

    def f(u):
        c = cost(u)
        state["n"] += 1
        if c <= target and state["hit"] is None:
            state["hit"] = state["n"]
        return c

    res = minimize(f, x0, method="Nelder-Mead", options=dict(maxfev=budget))
    return state["hit"], state["n"], float(res.fun)
