"""``batching`` (issue 7): K subjects' fits in one ``vmap``-ped call against the same
fits one subject at a time."""

from __future__ import annotations

import os
import time

import numpy as np


def run():
    """Issue 7, batching across subjects: K subjects' fits in one ``vmap``-ped call against
    the same fits one subject at a time, in this process (the ``cohort`` section runs it with one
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
    n_u = len(pad[0].params)  # the solver's vector: one entry per parameter
    u0 = jnp.zeros(n_u)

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
    U0 = jnp.zeros((k, n_u))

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
