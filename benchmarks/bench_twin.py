"""``twin``: the differentiable twin's Jacobian of every stride length of the paper preset
with respect to a left/right pair's parameters: compile time, then time per call."""

from __future__ import annotations

import time

import numpy as np


def run():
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
