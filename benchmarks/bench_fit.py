"""``fit`` (issue 6, Efficiency): the gradient-based fit against derivative-free search
on the same cost, 0.5 |r|^2 of the mocap objective in the fit's unconstrained parameters,
at the final temperature on the twin, and on the runtime (hard stance)."""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from bench_counting import counted, first_hit
from bench_search import nm_default, search


def _fit_problem(seed: int = 0):
    """The mocap objective on 2 trials per subject of a foot-mounted paper pair (2
    subjects x 2 trials x 2 legs = 8 legs; 8 free parameters: the two devices' rates and
    scales, a threshold per subject and leg), built as :func:`calib.calibrate.calibrate`
    builds its first round. Also returns the first-call cost of the runtime in this
    process (numba's on-disk cache load, or nothing when an earlier section ran it)."""
    from calib.calibrate import CalibrationSpec, initial_problem
    from pipeline.params import LegParams
    from pipeline.process import process_leg
    from pipeline.sim import simulate_study

    sim = simulate_study("paper", seed=seed, mount="foot", n_trials=2)
    spec = CalibrationSpec({"mocap": 1.0}, base=LegParams())
    first = sim.study.trials[0].leg("left")
    calls = []
    for _ in range(3):
        t0 = time.perf_counter()
        process_leg(first.acc_m_s2, first.gyr_rad_s, 256.0, spec.base)
        calls.append(time.perf_counter() - t0)
    runtime_first_s = calls[0] - min(calls[1:])
    su = initial_problem(sim.study.trials, spec)
    problem, legs = su.problem, su.legs
    return problem, legs, spec, runtime_first_s


class _RuntimeStrides(NamedTuple):
    """The runtime's strides in the twin's output layout, ``(legs, slots)`` arrays: what
    :func:`calib.objectives.mocap_residuals` reads."""

    length_m: np.ndarray
    length_horizontal_m: np.ndarray
    duration_s: np.ndarray


def _runtime_cost_fn(problem, legs, spec):
    """``values -> 0.5 |r|^2`` of the mocap objective's residuals
    (:func:`calib.objectives.mocap_residuals`, times the square root of its weight) on the
    runtime's strides (:func:`pipeline.process.process_leg` per leg, hard stance) against
    the fit's targets, and ``u -> values``, the fit's bounded map (:func:`calib.fit._values`).

    Stride ``k`` of a leg is compared with target slot ``k``, as in the twin; a slot the
    runtime no longer reaches counts as an IMU stride of length and duration 0; parameters
    at which the runtime fails (no stance) cost 1e9. At the start this cost equals the
    twin's at the hard limit to 1e-9."""
    from calib import fit as F
    from calib._jax import jnp
    from calib.calibrate import _leg_params
    from calib.objectives import mocap_residuals
    from pipeline.errors import InputError
    from pipeline.process import process_leg

    init, lo, hi = F._init_bounds(problem)
    free = jnp.asarray(problem.free)
    t = problem.targets
    L, S = t.ref_mask.shape
    every_slot = np.ones((L, S), bool)
    w = np.sqrt(problem.weights["mocap"])

    def values(u):
        return np.asarray(F._values(init, lo, hi, free, F.full_u(problem, jnp.asarray(u, float))))

    def cost(vals):
        length, length_h, dur = np.zeros((L, S)), np.zeros((L, S)), np.zeros((L, S))
        for i, leg in enumerate(legs):
            p = _leg_params(spec, vals[problem.index[i]])
            try:
                s = process_leg(
                    leg.recording.acc_m_s2, leg.recording.gyr_rad_s, p.fs_effective_hz, p
                ).strides
            except InputError:
                return 1e9
            k = min(s.n, S)
            length[i, :k] = s.length_m[:k]
            length_h[i, :k] = s.length_horizontal_m[:k]
            dur[i, :k] = s.duration_s[:k]
        out = _RuntimeStrides(length, length_h, dur)
        r = w * np.asarray(mocap_residuals(out, every_slot, vals[problem.rate_index], t))
        return float(0.5 * r @ r)

    return cost, values


def _twin_cost_fn(args, calls: list | None = None):
    """``u -> 0.5 |r|^2`` of the twin's residuals through a fresh jit of the production
    residual (its first call compiles); each call's seconds are appended to ``calls``."""
    import equinox as eqx

    from calib import fit as F
    from calib._jax import jnp

    jit_nm = eqx.filter_jit(lambda u, a: F._residual_fn(u, a))

    def cost(u):
        s = time.perf_counter()
        r = np.asarray(jit_nm(jnp.asarray(u), args))
        if calls is not None:
            calls.append(time.perf_counter() - s)
        return float(0.5 * r @ r)

    return cost


def _time(fn, *a):
    s = time.perf_counter()
    fn(*a)
    return time.perf_counter() - s


def run():
    """Issue 6, Efficiency: the gradient-based fit against derivative-free search on the
    same cost, 0.5 |r|^2 of the mocap objective in the fit's unconstrained parameters, at
    the final temperature on the twin, and on the runtime (hard stance)."""
    import jax

    from calib import fit as F
    from calib._jax import jnp

    t0 = time.perf_counter()
    problem, legs, spec, runtime_first_s = _fit_problem()
    T = F.DEFAULT_TEMPERATURES[-1]
    n_free = int(problem.free.sum())
    assert n_free == len(problem.params)  # every value free: u is per free value and per value
    u0 = np.zeros(n_free)
    n_strides = int(np.asarray(problem.batch.data.stride_mask).sum())
    print(
        f"[fit] mocap objective, paper preset (seed 0), foot mount, 2 trials per subject: "
        f"{problem.batch.n_legs} legs, {n_strides} strides, {n_free} free parameters "
        f"(rate and scale of each device, a threshold per subject and leg); built in "
        f"{time.perf_counter() - t0:.1f} s"
    )
    args = F._args(problem, T)

    # 1. gradient-based. (a) one Levenberg-Marquardt run at the final temperature from the
    # start, the first compiled call of this process (cold), then warm; (b) calib.fit.solve
    # (3 threshold starts at the softest temperature, annealed to the final one, then
    # standard errors), whose first call reuses the Levenberg-Marquardt loop compiled in (a)
    def lm1(residual=F.residual_fn):
        sol, _, _ = F._least_squares(jnp.asarray(u0), F._args(problem, T), 40, residual)
        r = F.residual_vector(problem, sol.value, T, residual=residual)
        return float(0.5 * r @ r)

    lm1_cold = _time(lm1)
    lm1_warm = _time(lm1)
    lm_compile = lm1_cold - lm1_warm
    t_first = time.perf_counter()
    fr = F.solve(problem)
    solve_first = time.perf_counter() - t_first
    solve_warm = _time(F.solve, problem)
    solve_cold = solve_first + lm_compile
    target_twin = fr.cost_after
    lm1_cost = lm1()
    tol = (1.01, 1.001)
    # the counting copies: compile once, then counted warm runs (events with host times)
    counted(lm1)
    lm1_cost_c, ev_lm1, t0_lm1 = counted(lm1)
    counted(lambda res: F.solve(problem, residual=res))
    fr_c, ev_solve, t0_solve = counted(lambda res: F.solve(problem, residual=res))
    assert abs(fr_c.cost_after - target_twin) <= 1e-9 * max(1.0, target_twin)
    assert abs(lm1_cost_c - lm1_cost) <= 1e-9 * max(1.0, lm1_cost)
    t_solve_counted = ev_solve[-1][3] - t0_solve

    # cost of one residual and one Jacobian of the batch (production jit, warm)
    def med(fn, k=7):
        out = []
        for i in range(k):
            uk = jnp.asarray(u0 + 1e-3 * (i + 1))
            out.append(_time(lambda v: jax.block_until_ready(fn(v)), uk))
        return float(np.median(out))

    t_f = med(lambda u: F._residual_jit(u, args))
    t_j = med(lambda u: F._jacobian_jit(u, args))
    ratio = t_j / t_f

    rows = {}  # (method, where) -> dict per tolerance and totals

    def grad_row(name, events, t0_ev, warm_total, cold_total, final):
        nf = sum(k == "f" for k, *_ in events)
        nj = sum(k == "J" for k, *_ in events)
        per = {}
        for m in tol:
            h = first_hit(events, t0_ev, m * target_twin, T)
            if h is not None:
                hf, hj, ht = h
                per[m] = (
                    f"{hf} f + {hj} J",
                    hf + 3 * hj,
                    hf + ratio * hj,
                    ht,
                    ht + (cold_total - warm_total),
                )
        rows[(name, "twin")] = dict(
            per=per,
            total=(f"{nf} f + {nj} J", nf + 3 * nj, nf + ratio * nj, warm_total, cold_total),
            final=final,
        )

    grad_row(
        "LM solve (3 starts, anneal, SEs)", ev_solve, t0_solve, solve_warm, solve_cold, target_twin
    )
    grad_row("LM, one run at final T from start", ev_lm1, t0_lm1, lm1_warm, lm1_cold, lm1_cost)

    def search_row(name, where, hits, n_all, t_all, best, cold_extra, targets):
        per = {
            m: (
                f"{hits[tg][0]} f",
                hits[tg][0],
                hits[tg][0],
                hits[tg][1] - cold_extra[0],
                hits[tg][1] - cold_extra[0] + cold_extra[1],
            )
            for m, tg in zip(tol, targets, strict=True)
            if tg in hits
        }
        rows[(name, where)] = dict(
            per=per,
            total=(
                f"{n_all} f",
                n_all,
                n_all,
                t_all - cold_extra[0],
                t_all - cold_extra[0] + cold_extra[1],
            ),
            final=best,
        )

    # 2. Nelder-Mead on the twin at the final temperature, through a fresh jit of the
    # production residual (its first call compiles: cold includes it, warm does not)
    budget_nm, step = 2000, 0.5
    calls = []
    twin_cost = _twin_cost_fn(args, calls)

    tg_twin = [m * target_twin for m in tol]
    hits, n_all, t_all, best = search(twin_cost, u0, tg_twin, "nm", budget_nm, step=step)
    compile_nm = calls[0] - float(np.median(calls[1:]))
    nm_name = f"Nelder-Mead (simplex step {step} in u)"
    search_row(nm_name, "twin", hits, n_all, t_all, best, (compile_nm, compile_nm), tg_twin)

    # Nelder-Mead's count depends on its initial simplex: other steps, and scipy's default
    # (5 % of each non-zero entry, 0.00025 for a zero one: every entry of u0 is zero)
    sweep = []
    for st in (0.1, 0.25, 1.0, 2.0, None):
        if st is None:
            sweep.append(("scipy default", *nm_default(twin_cost, u0, tg_twin[0], budget_nm)))
        else:
            h, n, _, b = search(twin_cost, u0, tg_twin[:1], "nm", budget_nm, step=st)
            sweep.append((f"{st:g}", h[tg_twin[0]][0] if h else None, n, b))

    # runtime: the same cost from process_leg's strides; its target is the runtime's cost
    # at the gradient fit's values
    rt_cost, rt_values = _runtime_cost_fn(problem, legs, spec)
    target_rt = rt_cost(fr.values)
    rt0 = rt_cost(rt_values(u0))
    t_rt = float(np.median([_time(rt_cost, rt_values(u0)) for _ in range(5)]))
    tg_rt = [m * target_rt for m in tol]
    hits, n_all, t_all, best = search(
        lambda u: rt_cost(rt_values(u)), u0, tg_rt, "nm", budget_nm, step=step
    )
    search_row(nm_name, "runtime", hits, n_all, t_all, best, (0.0, runtime_first_s), tg_rt)

    # 3. Optuna TPE (random search without optuna) on the runtime over the values' ranges
    # (thresholds log-uniform), the start enqueued first, fixed budget
    budget_tpe = 500
    space = [(*p.bounds, p.kind == "threshold") for p in problem.params if p.free]
    full = rt_values(u0).copy()
    x0 = full[problem.free].copy()

    def rt_cost_x(x):
        full[problem.free] = x
        return rt_cost(full)

    try:
        import optuna  # noqa: F401

        how, name = "tpe", f"Optuna TPE (seed 0), {budget_tpe} trials"
    except ImportError:
        how, name = "random", f"random search (no optuna), {budget_tpe} trials"
    hits, n_all, t_all, best = search(rt_cost_x, x0, tg_rt, how, budget_tpe, space=space)
    search_row(name, "runtime", hits, n_all, t_all, best, (0.0, runtime_first_s), tg_rt)

    print(
        f"  one residual of the batch {t_f * 1e3:.0f} ms, one Jacobian ({n_free} columns) "
        f"{t_j * 1e3:.0f} ms = {ratio:.1f} residuals timed (counted: 3 = 1 primal + 2 "
        f"tangent passes per leg); one runtime cost (process_leg x {len(legs)}) "
        f"{t_rt * 1e3:.0f} ms"
    )
    print(
        f"  cost 0.5|r|^2 at the start: twin (T={T:g}) {fr.cost_before:.1f}, runtime "
        f"{rt0:.1f}; gradient fit (solve): twin {target_twin:.3f}, runtime at its values "
        f"{target_rt:.3f}"
    )
    print(
        f"  solve: warm {solve_warm:.1f} s (counted copy {t_solve_counted:.1f} s), first "
        f"call {solve_first:.1f} s after the LM loop was compiled (its cold below adds that "
        f"compile, {lm_compile:.0f} s); one LM run: cold {lm1_cold:.1f} s, warm "
        f"{lm1_warm:.1f} s. Times to a cost are host times of the counted warm runs (+ the "
        f"compile for cold); the runtime's cold adds its first-call cost"
    )
    head = (
        f"  {'method':<38} {'where':<8} {'evaluations':>15} {'fwd eq':>7} {'timed':>6} "
        f"{'warm s':>7} {'cold s':>7}"
    )
    for m in tol:
        print(
            f"\n  to reach the gradient fit's cost + {(m - 1) * 100:g} % "
            f"(twin {m * target_twin:.3f}, runtime {m * target_rt:.3f}):"
        )
        print(head + f" {'best cost':>10}")
        for (name, where), row in rows.items():
            got = row["per"].get(m)
            if got is None:
                ev, c, tm, w, cold = row["total"]
                ev = f"not in {ev}"
            else:
                ev, c, tm, w, cold = got
            print(
                f"  {name:<38} {where:<8} {ev:>15} {c:7.0f} {tm:6.0f} {w:7.1f} {cold:7.1f} "
                f"{row['final']:10.3f}"
            )
    print("\n  whole runs (to convergence or budget):")
    print(head + f" {'best cost':>10}")
    for (name, where), row in rows.items():
        ev, c, tm, w, cold = row["total"]
        print(
            f"  {name:<38} {where:<8} {ev:>15} {c:7.0f} {tm:6.0f} {w:7.1f} {cold:7.1f} "
            f"{row['final']:10.3f}"
        )
    print("\n  ratios at + 1 % (derivative-free / gradient; '>=' where it did not reach):")
    for gname in ("LM solve (3 starts, anneal, SEs)", "LM, one run at final T from start"):
        g = rows[(gname, "twin")]["per"].get(1.01)
        if g is None:
            continue
        for (name, where), row in rows.items():
            if name.startswith("LM"):
                continue
            got = row["per"].get(1.01)
            _, c, tm, w, cold = got if got is not None else row["total"]
            ge = "" if got is not None else ">= "
            print(
                f"  {name} ({where}) / {gname}: forward-pass equivalents {ge}{c / g[1]:.1f} x"
                f" (timed {ge}{tm / g[2]:.1f} x), warm wall {ge}{w / g[3]:.2f} x, cold wall "
                f"{ge}{cold / g[4]:.2f} x"
            )
    print(
        f"  Nelder-Mead on the twin, other initial simplex steps (evaluations to + 1 %, of "
        f"a budget of {budget_nm}): "
        + "; ".join(
            f"{st}: {h if h else 'not reached'}" + ("" if h else f" (best {b:.2f} in {n})")
            for st, h, n, b in sweep
        )
    )
    print(
        f"  cold: the Levenberg-Marquardt loop compiles in {lm_compile:.0f} s, the twin "
        f"residual alone in {compile_nm:.1f} s; the runtime's first call costs "
        f"{runtime_first_s:.2f} s (numba's on-disk cache)"
    )
    _threshold_profile(problem, fr, args, target_twin)
    _fit_spread(
        g1=rows[("LM, one run at final T from start", "twin")]["per"].get(1.01),
        nm=rows[(nm_name, "twin")]["per"].get(1.01),
        step=step,
        budget=budget_nm,
    )


def _threshold_profile(problem, fr, args, target, half=0.1, step=0.0025):
    """Why the gradient fit creeps: the cost at the final temperature along each fitted
    threshold (the other values held at the fit), on a grid of ``step`` m/s^2 within
    ``half`` of the fitted value. Prints how far each way the cost stays within + 1 %, and
    what it is 0.02 m/s^2 beyond the fit on each side."""
    from calib import fit as F
    from calib._jax import jnp

    init, lo, hi = (np.asarray(a) for a in F._init_bounds(problem))
    free = np.flatnonzero(problem.free)
    u_fit = F.logit_bounded(fr.values[free], lo[free], hi[free]) - F.logit_bounded(
        init[free], lo[free], hi[free]
    )
    offsets = np.arange(-half, half + step / 2, step)
    print(
        f"\n  the cost along each threshold at the final temperature, the others held at the "
        f"gradient fit (grid {step:g} m/s^2; + 1 % of the fit's cost is {0.01 * target:.2f}):"
    )
    for j, i in enumerate(free):
        p = problem.params[i]
        if p.kind != "threshold":
            continue
        costs = []
        for d in offsets:
            v = np.clip(fr.values[i] + d, lo[i] + 1e-9, hi[i] - 1e-9)
            u = u_fit.copy()
            u[j] = F.logit_bounded(v, lo[i], hi[i]) - F.logit_bounded(init[i], lo[i], hi[i])
            r = np.asarray(F._residual_jit(jnp.asarray(u), args))
            costs.append(0.5 * r @ r)
        rel = np.asarray(costs) / target - 1.0
        mid = int(np.argmin(np.abs(offsets)))
        inside = rel <= 0.01
        below = mid - next((k for k in range(mid, -1, -1) if not inside[k]), -1) - 1
        above = next((k for k in range(mid, len(rel)) if not inside[k]), len(rel)) - mid - 1
        k2 = int(round(0.02 / step))
        edge = below == mid or above == len(rel) - 1 - mid
        print(
            f"  {p.name:<40} fitted {fr.values[i]:.3f}: within + 1 % from "
            f"-{below * step:.4f} to +{above * step:.4f} m/s^2"
            f"{' (a grid edge)' if edge else ''}; 0.02 below {rel[mid - k2]:+.1%}, "
            f"0.02 above {rel[mid + k2]:+.1%}"
        )
    for e in fr.edges:
        print(f"  {e.verdict()}")


def _fit_spread(g1, nm, step, budget, seeds=(1, 2, 3, 4)):
    """The two figures of the ratio (one LM run at the final temperature from the start,
    Nelder-Mead on the twin with the same simplex) on the same set-up simulated with other
    seeds, so that the seed-0 ratio can be read against its spread."""

    from calib import fit as F
    from calib._jax import jnp

    T = F.DEFAULT_TEMPERATURES[-1]
    out = [(0, g1[1] if g1 else None, nm[1] if nm else None)]
    for seed in seeds:
        problem = _fit_problem(seed)[0]
        n_free = int(problem.free.sum())
        target = 1.01 * F.solve(problem).cost_after

        def lm1(residual, problem=problem, n_free=n_free):
            F._least_squares(jnp.zeros(n_free), F._args(problem, T), 40, residual)

        _, events, t0 = counted(lm1)
        hit = first_hit(events, t0, target, T)
        cost = _twin_cost_fn(F._args(problem, T))
        hits, *_ = search(cost, np.zeros(n_free), [target], "nm", budget, step=step)
        out.append(
            (
                seed,
                hit[0] + 3 * hit[1] if hit else None,
                hits[target][0] if target in hits else None,
            )
        )
    print(
        "\n  the same ratio on the set-up simulated with other seeds (forward-pass equivalents "
        "to + 1 %: one LM run at final T from the start / Nelder-Mead on the twin):"
    )
    both = [(s, g, n) for s, g, n in out if g and n]
    for seed, g, n in out:
        ratio = f"{n / g:.1f} x" if g and n else "not reached"
        print(f"  seed {seed}: LM {g}, Nelder-Mead {n}: {ratio}")
    if both:
        ratios = sorted(n / g for _, g, n in both)
        tot = sum(n for *_, n in both) / sum(g for _, g, _ in both)
        print(
            f"  {len(both)} seeds: median {np.median(ratios):.1f} x, range {ratios[0]:.1f} to "
            f"{ratios[-1]:.1f} x, totals {tot:.1f} x (goal 10 x)"
        )
