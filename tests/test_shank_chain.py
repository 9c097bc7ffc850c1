"""experiments/shank_chain.py: the two-link leg's shank angle in closed form, a hip that
every ankle can reach, and the probe restoring the simulator."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import experiment

C = experiment("shank_chain")


def test_a_straight_leg_under_the_hip_is_upright_and_a_bent_one_leans_its_knee_forward():
    L = C.SHANK_M + C.THIGH_M
    ankle = np.zeros((1, 2))
    assert C.chain_pitch(ankle, np.array([[0.0, L]]))[0] == pytest.approx(0.0, abs=1e-6)
    # hip 0.1 m lower: the knee bends forward, the shank leans by the law of cosines
    d = L - 0.1
    want = np.arccos((C.SHANK_M**2 + d**2 - C.THIGH_M**2) / (2 * C.SHANK_M * d))
    assert C.chain_pitch(ankle, np.array([[0.0, d]]))[0] == pytest.approx(want)
    # hip ahead of the ankle (late stance): the shank leans further forward
    ahead = C.chain_pitch(ankle, np.array([[0.3, d * 0.95]]))[0]
    assert ahead > want


def test_the_hip_stays_within_reach_of_both_ankles():
    fs = 500.0
    t = np.arange(0, 6, 1 / fs)
    # two ankles stepping alternately: forward 1.4 m per stride, lifted in swing
    prog = 0.7 * t
    wob = 0.35 * np.sin(2 * np.pi * t / 1.1)
    lift = np.clip(np.sin(2 * np.pi * t / 1.1), 0, None) * 0.1
    ankles = {
        "left": np.column_stack([prog + wob, np.zeros_like(t), 0.08 + lift]),
        "right": np.column_stack([prog - wob, np.zeros_like(t), 0.08 + lift[::-1]]),
    }
    hip = C.hip_path(ankles, fs)
    for a in ankles.values():
        dist = np.hypot(hip[:, 0] - a[:, 0], hip[:, 1] - a[:, 2])
        assert dist.max() <= C.REACH * (C.SHANK_M + C.THIGH_M) + 1e-9


def test_the_probe_swaps_the_shank_pitch_and_restores_the_simulator():
    import pipeline.sim.trial as T
    from pipeline.sim import simulate_study

    before = T.build_leg_model, T.evaluate_leg
    plain = simulate_study("paper", seed=3, n_trials=1).trials[0].trial.leg("left")
    with C.chained_simulator() as corrs:
        chained = simulate_study("paper", seed=3, n_trials=1).trials[0].trial.leg("left")
    assert (T.build_leg_model, T.evaluate_leg) == before
    assert corrs and all(0.5 < c < 1.0 for walk in corrs for c in walk.values())
    assert plain.gyr_rad_s.shape == chained.gyr_rad_s.shape
    assert not np.allclose(plain.gyr_rad_s, chained.gyr_rad_s)
    again = simulate_study("paper", seed=3, n_trials=1).trials[0].trial.leg("left")
    assert np.array_equal(plain.gyr_rad_s, again.gyr_rad_s)
