"""``make bench``: throughput and memory of gaitcal, with peers measured in the same run.

Each section prints its numbers; nothing here is a test. Run one section with
``python benchmarks/run.py pipeline`` (sections: pipeline, command, memory, twin, fit,
cohort; ``batching`` runs inside cohort, in a process of one XLA thread).
"""

from __future__ import annotations

import functools
import os

# one core for the in-process figures: BLAS and XLA single-threaded
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
FS = 256.0


def _best(fn, repeat=5):
    fn()  # warm-up (numba compile or cache load)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def long_recording(minutes: float, seed: int = 0):
    """A long shank-like walk at 256 Hz: simulated trials joined end to end (each starts
    and ends at rest), or the real x-IMU straight walk tiled when the simulator is absent."""
    n_target = int(minutes * 60 * FS)
    try:
        from pipeline.sim import simulate_study

        sim = simulate_study("cohort", seed=seed, n_subjects=2, n_trials=2, noise=True)
        legs = {"left": [], "right": []}
        for t in sim.study.trials:
            for side in ("left", "right"):
                rec = t.leg(side)
                legs[side].append(np.hstack([rec.acc_m_s2, rec.gyr_rad_s]))
        out = {}
        for side, blocks in legs.items():
            block = np.vstack(blocks)
            reps = int(np.ceil(n_target / block.shape[0]))
            out[side] = np.tile(block, (reps, 1))[:n_target]
        return out["left"], out["right"], "simulated shank walks, joined"
    except ImportError:
        import pandas as pd

        df = pd.read_csv(SHARED / "ximu-gait-tracking" / "straightLine_CalInertialAndMag.csv")
        block = np.hstack(
            [
                df.iloc[int(6 * FS) : int(26 * FS), 4:7].to_numpy() * 9.80665,
                np.deg2rad(df.iloc[int(6 * FS) : int(26 * FS), 1:4].to_numpy()),
            ]
        )
        reps = int(np.ceil(n_target / block.shape[0]))
        rec = np.tile(block, (reps, 1))[:n_target]
        return rec, rec.copy(), "real x-IMU straight walk (6-26 s), tiled"


def bench_pipeline():
    from pipeline.params import LegParams
    from pipeline.process import process_leg

    left, right, what = long_recording(10)
    n = left.shape[0] + right.shape[0]
    print(f"[pipeline] both legs of a 10-minute {FS:g} Hz recording ({what}): {n} samples")
    p = LegParams()

    def run():
        for leg in (left, right):
            process_leg(leg[:, :3], leg[:, 3:], FS, p)

    t = _best(run)
    print(f"  gaitcal pipeline (mahony): {n / t / 1e6:.2f} M samples/s ({t * 1e3:.0f} ms)")
    pv = LegParams(ahrs="vqf")
    t = _best(lambda: [process_leg(x[:, :3], x[:, 3:], FS, pv) for x in (left, right)], repeat=3)
    print(f"  gaitcal pipeline (vqf):    {n / t / 1e6:.2f} M samples/s ({t * 1e3:.0f} ms)")
    try:
        import imufusion
    except ImportError:
        print("  imufusion: not installed")
    else:
        m = 60 * int(FS)  # one minute of samples is enough for a per-sample rate
        gyr_deg = np.rad2deg(left[:m, 3:])
        acc_g = left[:m, :3] / 9.80665

        def fusion():
            ahrs = imufusion.Ahrs()
            ahrs.set_sample_period(1.0 / FS)
            for k in range(m):
                ahrs.update_no_magnetometer(gyr_deg[k], acc_g[k])

        t = _best(fusion, repeat=3)
        print(
            f"  imufusion AHRS loop alone (C, called per sample from Python): "
            f"{m / t / 1e6:.2f} M samples/s"
        )
    try:
        import gaitmap  # noqa: F401
    except ImportError:
        print(
            "  gaitmap trajectory pipeline: not installed here (not a dependency); "
            "the issue quotes about 0.06 M samples/s"
        )


def _write_canonical(path: Path, block: np.ndarray) -> None:
    from pipeline.io import write_canonical_imu
    from pipeline.types import LegRecording

    rec = LegRecording(block[:, :3], block[:, 3:], FS, "left")
    write_canonical_imu(rec, path, force=True)


def bench_command():
    sizes_min = (10, 25, 40, 60)
    left, _, what = long_recording(max(sizes_min))
    exe = Path(sys.executable).with_name("gaitcal")
    with tempfile.TemporaryDirectory() as tmp:
        ns, best_s = [], []
        for minutes in sizes_min:
            n = int(minutes * 60 * FS)
            path = Path(tmp) / f"walk_{minutes}min.csv"
            _write_canonical(path, left[:n])
            best = np.inf
            for _ in range(4):
                t0 = time.perf_counter()
                subprocess.run(
                    [
                        str(exe),
                        "process",
                        str(path),
                        "--fs",
                        str(FS),
                        "--out",
                        str(Path(tmp) / "s.csv"),
                        "--force",
                    ],
                    check=True,
                    capture_output=True,
                )
                best = min(best, time.perf_counter() - t0)
            mb = path.stat().st_size / 1e6
            path.unlink()
            ns.append(n)
            best_s.append(best)
            print(
                f"[command] gaitcal process on {minutes} min ({n} samples, {mb:.0f} MB): "
                f"{best:.2f} s (best of 4)"
            )
        slope, start = np.polyfit(np.asarray(ns, float), np.asarray(best_s), 1)
        print(
            f"[command] whole command, CSV parsing included, start-up excluded (slope of the "
            f"best times against size, {len(ns)} sizes): {1 / slope / 1e6:.2f} M samples/s; "
            f"start-up {start:.2f} s"
        )


def bench_memory():
    from pipeline.params import LegParams
    from pipeline.process import process_leg

    left, _, what = long_recording(60)
    acc, gyr = np.ascontiguousarray(left[:, :3]), np.ascontiguousarray(left[:, 3:])
    raw = acc.nbytes + gyr.nbytes
    process_leg(acc[:5000], gyr[:5000], FS, LegParams())  # compile outside the measurement
    tracemalloc.start()
    process_leg(acc, gyr, FS, LegParams())
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(
        f"[memory] one-hour recording, one leg ({acc.shape[0]} samples, raw arrays "
        f"{raw / 1e6:.0f} MB): peak allocation {peak / 1e6:.0f} MB = {peak / raw:.1f} x raw"
    )


def bench_twin():
    import jax

    from calib._jax import jnp
    from calib.batch import LegKey, batch_jacobian, batch_outputs, build_batch
    from pipeline.params import LegParams
    from pipeline.sim import simulate_study

    sim = simulate_study("paper", seed=0)  # 12 trials, 2 legs, shank
    p = LegParams()
    legs = [
        (LegKey(t.subject, t.trial, side, t.leg(side).device), t.leg(side), 256.0, p)
        for t in sim.study.trials
        for side in ("left", "right")
    ]
    b = build_batch(legs)
    # the six parameters of the pair: threshold, rate and scale of each side
    x = jnp.asarray([p.stationary_threshold_m_s2] * 2 + [256.0] * 2 + [1.0] * 2)
    index = jnp.asarray([[0, 2, 4] if k.side == "left" else [1, 3, 5] for k in b.keys])
    n_strides = int(np.asarray(b.data.stride_mask).sum())
    print(
        f"[twin] paper preset: {b.n_legs} legs, buffer {b.data.acc_m_s2.shape[1]} samples, "
        f"{n_strides} strides; Jacobian of every stride length (and endpoint) with respect "
        "to the pair's 6 parameters, temperature 0.02 m/s^2"
    )
    t0 = time.perf_counter()
    jax.block_until_ready(batch_jacobian(b.data, x, index, 0.02, b.settings))
    t_compile = time.perf_counter() - t0
    times = []
    for k in range(7):
        xk = x * (1 + 1e-3 * (k + 1))  # new values: must not recompile
        t0 = time.perf_counter()
        jax.block_until_ready(batch_jacobian(b.data, xk, index, 0.02, b.settings))
        times.append(time.perf_counter() - t0)
    print(
        f"  compile + first call: {t_compile:.1f} s; per Jacobian after compilation: "
        f"median {np.median(times) * 1e3:.0f} ms (min {min(times) * 1e3:.0f} ms); "
        f"compiled versions: {batch_jacobian._cache_size()}"
    )
    t0 = time.perf_counter()
    jax.block_until_ready(batch_outputs(b.data, x, index, 0.02, b.settings))
    t_c = time.perf_counter() - t0
    tv = []
    for k in range(7):
        t0 = time.perf_counter()
        jax.block_until_ready(batch_outputs(b.data, x * (1 + 1e-3 * k), index, 0.02, b.settings))
        tv.append(time.perf_counter() - t0)
    print(f"  value only: compile {t_c:.1f} s, median {np.median(tv) * 1e3:.0f} ms")


# --- fit: gradient-based calibration against derivative-free search (issue 6, Efficiency)


class _Reached(Exception):
    """Raised inside a derivative-free search's objective once the target cost is reached."""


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


def _runtime_cost_fn(problem, legs, spec):
    """``values -> 0.5 |r|^2`` with the residuals of :func:`calib.objectives.mocap_residuals`
    formed in numpy from the runtime's strides (:func:`pipeline.process.process_leg` per
    leg, hard stance) against the same targets, and ``u -> values`` (the fit's bounded map).

    Stride ``k`` of a leg is compared with target slot ``k``, as in the twin; a slot the
    runtime no longer reaches counts as an IMU stride of length and duration 0; parameters
    at which the runtime fails (no stance) cost 1e9. At the start this cost equals the
    twin's at the hard limit to 1e-9."""
    from calib.calibrate import _leg_params
    from calib.fit import _init_bounds
    from calib.objectives import SCALES
    from pipeline.errors import InputError
    from pipeline.process import process_leg

    init, lo, hi = (np.asarray(a) for a in _init_bounds(problem))
    free = problem.free
    frac = np.clip((init - lo) / (hi - lo), 1e-9, 1 - 1e-9)
    z0 = np.log(frac) - np.log1p(-frac)
    t = problem.targets
    S = t.ref_mask.shape[1]
    horizontal = bool(t.horizontal)
    w = np.sqrt(problem.weights["mocap"])
    fs_m, fs_sc, fs_ok = (np.asarray(a) for a in (t.fs_mocap_hz, t.fs_mocap_scale, t.fs_mocap_mask))

    def values(u):
        shift = np.zeros_like(init)
        shift[free] = np.asarray(u, float)
        return np.where(free, lo + (hi - lo) / (1 + np.exp(-(z0 + shift))), init)

    def cost(vals):
        length, dur = np.zeros((len(legs), S)), np.zeros((len(legs), S))
        for i, leg in enumerate(legs):
            p = _leg_params(spec, vals[problem.index[i]])
            try:
                s = process_leg(
                    leg.recording.acc_m_s2, leg.recording.gyr_rad_s, p.fs_effective_hz, p
                ).strides
            except InputError:
                return 1e9
            k = min(s.n, S)
            length[i, :k] = (s.length_horizontal_m if horizontal else s.length_m)[:k]
            dur[i, :k] = s.duration_s[:k]
        r_len = np.where(t.ref_mask, (length - t.ref_length_m) / SCALES["length_m"], 0.0)
        r_dur = np.where(t.duration_mask, (dur - t.ref_duration_s) / SCALES["duration_s"], 0.0)
        fs = vals[problem.rate_index]
        r_clock = np.where(fs_ok, (fs - fs_m) / fs_m / fs_sc, 0.0)
        r = w * np.concatenate([r_len.ravel(), r_dur.ravel(), r_clock])
        return float(0.5 * r @ r)

    return cost, values


#: Evaluations of the counting residual: (kind "f" or "J", cost 0.5|r|^2, temperature,
#: host time), appended by host callbacks as the compiled code runs.
_EVENTS: list[tuple[str, float, float, float]] = []


def _event_f(cost, temperature):
    _EVENTS.append(("f", float(cost), float(temperature), time.perf_counter()))


def _event_j(cost, temperature):
    _EVENTS.append(("J", float(cost), float(temperature), time.perf_counter()))


@functools.cache
def _counting_residual_fn():
    """A copy of :func:`calib.fit._residual_fn` that reports every evaluation through a
    host callback: ``f`` for a plain evaluation, ``J`` for a JVP-rule evaluation (a
    linearisation inside Levenberg-Marquardt, or a full Jacobian). Each JVP-rule evaluation
    runs :func:`calib.twin.leg_value_and_jacobian` once (one primal and two tangent
    passes per leg, whatever the number of directions pushed, the scale column being
    analytic), so it counts 3 forward passes; the value comes with it."""
    from functools import partial

    import jax

    from calib import fit as F
    from calib.batch import leg_values
    from calib.objectives import residuals
    from calib.twin import batch_differentiable

    def inner(data, thetas, fs, targets, temperature, settings, weights):
        out = batch_differentiable(data, thetas, temperature, settings)
        return residuals(out, data.stride_mask, fs, targets, weights)

    @partial(jax.custom_jvp, nondiff_argnums=(5,))
    def counted(data, thetas, fs, targets, temperature, settings, weights):
        r = inner(data, thetas, fs, targets, temperature, settings, weights)
        jax.debug.callback(_event_f, 0.5 * r @ r, temperature)
        return r

    @counted.defjvp
    def _(settings, primals, tangents):
        data, thetas, fs, targets, temperature, weights = primals
        r, dr = jax.jvp(
            lambda th, f: inner(data, th, f, targets, temperature, settings, weights),
            (thetas, fs),
            (tangents[1], tangents[2]),
        )
        jax.debug.callback(_event_j, 0.5 * r @ r, temperature)
        return r, dr

    def fn(u, args):
        (data, targets, init, lo, hi, free_idx, index, rate_idx, temperature, settings, weights) = (
            args
        )
        vals = F._values(init, lo, hi, free_idx, u)
        return counted(
            data, leg_values(vals, index), vals[rate_idx], targets, temperature, settings, weights
        )

    return fn


def _counted(run):
    """``run()`` with :mod:`calib.fit` using the counting residual; (result, events, start
    time)."""
    import jax

    from calib import fit as F

    fn = _counting_residual_fn()
    saved = F._residual_fn, F._residual_jit, F._jacobian_jit
    F._residual_fn, F._residual_jit = fn, _counting_jits()[0]
    F._jacobian_jit = _counting_jits()[1]
    _EVENTS.clear()
    t0 = time.perf_counter()
    try:
        out = run()
        jax.effects_barrier()
    finally:
        F._residual_fn, F._residual_jit, F._jacobian_jit = saved
    return out, list(_EVENTS), t0


@functools.cache
def _counting_jits():
    import equinox as eqx
    import jax

    fn = _counting_residual_fn()
    return eqx.filter_jit(fn), eqx.filter_jit(jax.jacfwd(fn))


def _first_hit(events, t0, target, temperature):
    """Forward-pass equivalents (counted: f = 1, J = 3; and with J weighted by
    ``events``' own ``ratio``) and seconds until the first evaluation at ``temperature``
    whose cost is within ``target``; None when none is."""
    nf = nj = 0
    for kind, cost, T, t in events:
        nf += kind == "f"
        nj += kind == "J"
        if abs(T - temperature) < 1e-12 and cost <= target:
            return nf, nj, t - t0
    return None


def _search(cost, x0, targets, method, budget, **kw):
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


def _nm_default(cost, x0, target, budget):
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


def bench_fit():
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
    def lm1():
        sol, _, _ = F._least_squares(jnp.asarray(u0), F._args(problem, T), 40)
        r = F.residual_vector(problem, sol.value, T)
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
    _counted(lm1)
    lm1_cost_c, ev_lm1, t0_lm1 = _counted(lm1)
    _counted(lambda: F.solve(problem))
    fr_c, ev_solve, t0_solve = _counted(lambda: F.solve(problem))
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
            h = _first_hit(events, t0_ev, m * target_twin, T)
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
    hits, n_all, t_all, best = _search(twin_cost, u0, tg_twin, "nm", budget_nm, step=step)
    compile_nm = calls[0] - float(np.median(calls[1:]))
    nm_name = f"Nelder-Mead (simplex step {step} in u)"
    search_row(nm_name, "twin", hits, n_all, t_all, best, (compile_nm, compile_nm), tg_twin)

    # Nelder-Mead's count depends on its initial simplex: other steps, and scipy's default
    # (5 % of each non-zero entry, 0.00025 for a zero one: every entry of u0 is zero)
    sweep = []
    for st in (0.1, 0.25, 1.0, 2.0, None):
        if st is None:
            sweep.append(("scipy default", *_nm_default(twin_cost, u0, tg_twin[0], budget_nm)))
        else:
            h, n, _, b = _search(twin_cost, u0, tg_twin[:1], "nm", budget_nm, step=st)
            sweep.append((f"{st:g}", h[tg_twin[0]][0] if h else None, n, b))

    # runtime: the same cost from process_leg's strides; its target is the runtime's cost
    # at the gradient fit's values
    rt_cost, rt_values = _runtime_cost_fn(problem, legs, spec)
    target_rt = rt_cost(fr.values)
    rt0 = rt_cost(rt_values(u0))
    t_rt = float(np.median([_time(rt_cost, rt_values(u0)) for _ in range(5)]))
    tg_rt = [m * target_rt for m in tol]
    hits, n_all, t_all, best = _search(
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
    hits, n_all, t_all, best = _search(rt_cost_x, x0, tg_rt, how, budget_tpe, space=space)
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

        def lm1(problem=problem, n_free=n_free):
            F._least_squares(jnp.zeros(n_free), F._args(problem, T), 40)

        _, events, t0 = _counted(lm1)
        hit = _first_hit(events, t0, target, T)
        cost = _twin_cost_fn(F._args(problem, T))
        hits, *_ = _search(cost, np.zeros(n_free), [target], "nm", budget, step=step)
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


# --- cohort: subjects per second, one and two workers; batching across subjects (issue 7)


def bench_cohort():
    """``gaitcal cohort`` on simulated shank subjects with six trials each (mocap
    objective, per-leg thresholds, pivot stance update).

    ``GAITCAL_BENCH_COHORT_SUBJECTS`` sets the cohort size (default 200, the issue's
    goal; a smaller one gives a quicker, extrapolated figure, marked as such). The same
    cohort is fitted on a LocalCluster of one and of two single-threaded workers, with a
    warm persistent compilation cache (a first pass fills it), so the figures are fitting
    throughput, not compile time. Batching across subjects: :func:`bench_batching`, in a
    process of one XLA thread.
    """
    import json
    import shutil

    from calib.cohort import CohortSpec, run_cohort
    from pipeline.sim import simulate_study, write_sim_study

    n = int(os.environ.get("GAITCAL_BENCH_COHORT_SUBJECTS", "200"))
    trials = int(os.environ.get("GAITCAL_BENCH_COHORT_TRIALS", "6"))
    tmp = Path(tempfile.mkdtemp(prefix="gaitcal-bench-cohort-"))
    cache = tmp / "jax-cache"
    try:
        sim = simulate_study("cohort", seed=11, n_subjects=n, n_trials=trials, mount="shank")
        manifest = write_sim_study(sim, tmp / "study")
        load = os.getloadavg()[0]
        print(
            f"[cohort] {n} subjects x {trials} trials (shank, mocap objective, per-leg "
            f"thresholds); {os.cpu_count()} CPUs, load average {load:.1f} at the start"
        )
        spec = CohortSpec({"mocap": 1.0}, zupt="pivot")
        t0 = time.perf_counter()
        run_cohort(manifest, spec, tmp / "warm", workers=2, progress=False, jax_cache=str(cache))
        print(
            f"  first pass (fills the compilation cache), 2 workers: "
            f"{time.perf_counter() - t0:.0f} s"
        )
        rate = {}
        for w in (1, 2):
            t0 = time.perf_counter()
            table = run_cohort(
                manifest, spec, tmp / f"w{w}", workers=w, progress=False, jax_cache=str(cache)
            )
            wall = time.perf_counter() - t0
            rate[w] = n / wall
            fit = [
                json.loads(p.read_text()).get("wall_s", np.nan)
                for p in (tmp / f"w{w}" / "subjects").glob("*.json")
            ]
            ok = int(table.groupby("subject")["status"].first().eq("ok").sum())
            print(
                f"  {w} worker(s): {wall:.0f} s for {n} subjects ({ok} fitted), "
                f"{rate[w]:.3f} subjects/s; per subject median {np.nanmedian(fit):.1f} s"
            )
        print(f"  two workers / one worker: {rate[2] / rate[1]:.2f}x (goal 1.7x)")
        eta = 200 / rate[2]
        tag = "" if n >= 200 else f" (extrapolated from {n} subjects)"
        print(f"  200 subjects on two workers: {eta / 60:.1f} min{tag} (goal under 10 min)")
        load = os.getloadavg()[0]
        print(f"  load average {load:.1f} at the end (other work on the machine slows both)")

        # batching across subjects: in a process of its own with one XLA thread, as a worker
        from calib.cohort import worker_env

        subprocess.run(
            [sys.executable, __file__, "batching"],
            check=True,
            env={**os.environ, **worker_env(None)},
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def bench_batching():
    """Issue 7, batching across subjects: K subjects' fits in one ``vmap``-ped call against
    the same fits one subject at a time, in this process (``bench_cohort`` runs it with one
    XLA thread, as a cohort worker has). Every subject is padded to the same fixed slots
    (buffer, contacts), which leaves its numbers unchanged (checked), so the subjects of
    a batch differ only in their data. Two levels: the twin's Jacobian of the residuals,
    and a whole Levenberg-Marquardt run (the fit's inner loop) at the first temperature,
    where the batch runs in lockstep until its slowest subject stops."""
    import equinox as eqx
    import jax
    import optimistix as optx

    from calib import fit as F
    from calib._jax import jnp
    from calib.calibrate import CalibrationSpec, initial_problem
    from pipeline.params import LegParams
    from pipeline.sim import simulate_study

    k = int(os.environ.get("GAITCAL_BENCH_BATCH_SUBJECTS", "4"))
    sim = simulate_study("cohort", seed=11, n_subjects=k, n_trials=6, mount="shank")
    spec = CalibrationSpec({"mocap": 1.0}, base=LegParams(zupt="pivot"))
    subjects = sim.study.subjects
    own = [initial_problem(sim.study.by_subject(s), spec) for s in subjects]
    nb, nc = max(o.n_buffer for o in own), max(o.n_contacts for o in own)
    pad = [
        initial_problem(sim.study.by_subject(s), spec, n_buffer=nb, n_contacts=nc).problem
        for s in subjects
    ]
    T = F.DEFAULT_TEMPERATURES[0]
    n_free = int(pad[0].free.sum())
    u0 = jnp.zeros(n_free)

    def live(problem):  # the residuals that are not padding, in order
        r = F.residual_vector(problem, u0, T)
        return r[r != 0]

    same = max(
        float(np.abs(live(o.problem) - live(p)).max()) for o, p in zip(own, pad, strict=True)
    )
    args = [F._args(p, T) for p in pad]
    stacked = jax.tree_util.tree_map(
        lambda *xs: jnp.stack(xs) if isinstance(xs[0], jax.Array) else xs[0], *args
    )
    U0 = jnp.zeros((k, n_free))

    def lm(u, a):
        sol = optx.least_squares(
            F._residual_fn,
            F.lm_solver(),
            u,
            a,
            max_steps=40,
            throw=False,
        )
        return sol.value, sol.stats["num_steps"]

    one_lm, many_lm = eqx.filter_jit(lm), eqx.filter_jit(eqx.filter_vmap(lm))
    many_jac = eqx.filter_jit(eqx.filter_vmap(jax.jacfwd(F._residual_fn)))

    def best(fn, reps=3):
        jax.block_until_ready(fn())
        ts = []
        for _ in range(reps):
            t0 = time.perf_counter()
            jax.block_until_ready(fn())
            ts.append(time.perf_counter() - t0)
        return min(ts)

    j1 = best(lambda: [F._jacobian_jit(u0, a) for a in args])
    jk = best(lambda: many_jac(U0, stacked))
    s1 = best(lambda: [one_lm(u0, a) for a in args], reps=2)
    sk = best(lambda: many_lm(U0, stacked), reps=2)
    singles = [one_lm(u0, a) for a in args]
    batched = many_lm(U0, stacked)
    diff = max(float(jnp.abs(batched[0][i] - singles[i][0]).max()) for i in range(k))
    steps = [int(x[1]) for x in singles]
    print(
        f"[batching] {k} cohort subjects (12 legs each), padded to one slot shape (buffer "
        f"{nb}, {nc} contacts; padding changes the residuals by {same:.1e}); one XLA thread"
    )
    print(
        f"  twin Jacobian of the residuals: {k} subjects one at a time {j1 * 1e3:.0f} ms, in "
        f"one vmap-ped call {jk * 1e3:.0f} ms: batching {j1 / jk:.2f}x"
    )
    print(
        f"  Levenberg-Marquardt at T = {T:g}: one at a time {s1:.1f} s ({steps} steps), "
        f"batched {sk:.1f} s (lockstep: {max(steps)} steps for all): batching {s1 / sk:.2f}x;"
        f" fitted u equal to {diff:.1e}"
    )


SECTIONS = {
    "pipeline": bench_pipeline,
    "command": bench_command,
    "memory": bench_memory,
    "twin": bench_twin,
    "fit": bench_fit,
    "cohort": bench_cohort,
    "batching": bench_batching,
}
#: run by ``make bench`` without arguments (batching runs inside cohort, one thread)
DEFAULT = ("pipeline", "command", "memory", "twin", "fit", "cohort")


def main(argv: list[str]) -> None:
    names = argv or list(DEFAULT)
    for name in names:
        SECTIONS[name]()


if __name__ == "__main__":
    main(sys.argv[1:])
