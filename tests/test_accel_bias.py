"""experiments/accel_bias.py: the horizontal axes in closed form, the patch restores the
runtime, and on the simulator a bias injected into a level foot walk is found again by the
level-floor fit (so its failure to find one device bias on the real walks is the data's)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import study as _study
from tests.conftest import experiment

C = experiment("accel_bias")


def test_the_horizontal_axes_are_those_gravity_does_not_read():
    rng = np.random.default_rng(1)
    for up in range(3):
        acc = rng.normal(0.0, 0.3, (500, 3))
        acc[:, up] -= 9.8  # pointing down on that axis
        still = np.zeros(500, bool)
        still[:100] = True
        assert C.horizontal_axes(acc, still) == tuple(k for k in range(3) if k != up)


def test_the_bias_patch_subtracts_per_recording_and_restores_the_runtime():
    original = _study.process_leg
    acc = np.ones((300, 3))
    seen = {}

    def fake(a, g, fs, p, **kw):
        seen["acc"] = a
        return "ran"

    _study.process_leg = fake
    try:
        with C.biased({C._key(acc): np.array([0.5, 0.0, -0.5])}):
            assert _study.process_leg(acc, None, 100.0, None) == "ran"
            assert np.allclose(seen["acc"], [[0.5, 1.0, 1.5]] * 300)
            other = np.zeros((300, 3))
            _study.process_leg(other, None, 100.0, None)
            assert seen["acc"] is other  # a recording without a bias is left as it is
        assert _study.process_leg is fake
    finally:
        _study.process_leg = original


@pytest.fixture(scope="module")
def level_walk():
    from pipeline.sim import simulate_study

    sim = simulate_study(
        "paper", seed=0, mount="foot", n_trials=1, device_errors=False, noise=False
    )
    rec = sim.trials[0].trial.leg("left")
    return rec.acc_m_s2, rec.gyr_rad_s, rec.fs_nominal_hz


@pytest.mark.parametrize("axis", [0, 1])
def test_a_bias_injected_into_a_simulated_level_walk_is_found_again(level_walk, axis):
    acc, gyr, fs = level_walk
    clean, _, _ = C.level_bias(acc, gyr, fs, "foot")
    inj = np.zeros(3)
    inj[axis] = 0.15
    b, before, after = C.level_bias(acc + inj, gyr, fs, "foot")
    # what the clean walk needs to be level (the algorithm's own climb, measured: about
    # 0.02 and 0.08 m/s^2) plus what was injected (measured: to 1e-4)
    assert b - clean == pytest.approx(inj, abs=0.01)
    rms = lambda c: float(np.sqrt(np.mean(c**2)))  # noqa: E731
    assert rms(after) < 0.5 * rms(before)
