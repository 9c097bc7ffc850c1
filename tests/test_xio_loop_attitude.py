"""The attitude probe of the x-io loop (experiments/xio_loop_attitude.py).

Its gated filter is the runtime's where it must be (no correction in motion, or the gate
always open); its variants leave the runtime as they found it; on
``../shared/data/xio-gait-tracking/short_walk.csv`` (skipped when absent) the runtime
variant reproduces the runtime's loop, and correcting the tilt in motion where the
accelerometer points near the vertical lowers the loop's climb (measured 158 -> 123 mm).
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import SHARED_DATA, experiment, shared_file

E = experiment("xio_loop_attitude")


def _signals(n=600, fs=200.0, seed=3):
    """A sensor that tilts and turns, with a specific force near 1 g and motion bursts."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    gyr = np.stack([0.8 * np.sin(2 * t), 0.5 * np.cos(3 * t), 0.3 * np.sin(t)], axis=1)
    gyr += 0.02 * rng.standard_normal((n, 3))
    acc = np.tile([0.3, -0.2, 9.7], (n, 1)) + 0.3 * rng.standard_normal((n, 3))
    acc[200:260] += [6.0, 0.0, 4.0]  # a burst far from the vertical
    stance = (np.arange(n) // 100) % 2 == 0
    return acc, gyr, fs, stance


def test_the_gated_filter_is_the_runtimes_without_correction_in_motion():
    from pipeline.orientation import mahony

    acc, gyr, fs, stance = _signals()
    q0 = np.array([0.99, 0.1, -0.05, 0.02])
    q0 /= np.linalg.norm(q0)
    ref = mahony(acc, gyr, fs, stance, q_init=q0, kp_stance=0.5, kp_motion=0.0)
    got = E.gated_mahony(acc, gyr, fs, stance, q0, 0.5, 0.0)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14)
    # the gate always open: the runtime's filter with that gain in motion
    ref = mahony(acc, gyr, fs, stance, q_init=q0, kp_stance=0.5, kp_motion=0.7)
    got = E.gated_mahony(acc, gyr, fs, stance, q0, 0.5, 0.7, max_angle_deg=180.0)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14)
    # a closed gate in the burst: the motion correction is not the ungated one's there
    gated = E.gated_mahony(acc, gyr, fs, stance, q0, 0.5, 0.7)
    assert np.abs(gated - ref).max() > 1e-4


def test_between_rests_bias_is_linear_between_the_runs_and_held_outside():
    gyr = np.zeros((100, 3))
    gyr[10:20] = [1.0, 0.0, -1.0]
    gyr[70:80] = [3.0, 2.0, 1.0]
    still = np.zeros(100, dtype=bool)
    still[10:20] = still[70:80] = True
    b = E.between_rests_bias(gyr, still)
    np.testing.assert_allclose(b[0], [1.0, 0.0, -1.0])
    np.testing.assert_allclose(b[99], [3.0, 2.0, 1.0])
    mid = (14.5 + 74.5) / 2  # the runs' middles 14.5 and 74.5
    np.testing.assert_allclose(np.interp(mid, np.arange(100), b[:, 1]), 1.0)
    np.testing.assert_allclose(E.first_rest_bias(gyr, still), [1.0, 0.0, -1.0])


def test_every_variant_restores_the_runtime():
    from pipeline import orientation, process

    saved = (process.estimate_orientation, process.gyro_bias, orientation.gyro_bias)
    for v in E.VARIANTS:
        with E.attitude(v):
            pass
        assert (process.estimate_orientation, process.gyro_bias, orientation.gyro_bias) == saved
    with pytest.raises(ValueError, match="unknown variant"):
        with E.attitude("kalman"):
            pass


def test_on_the_xio_loop_a_gated_correction_in_motion_lowers_the_climb():
    shared_file("xio-gait-tracking/short_walk.csv")
    total, _, vertical = E.xio_loop_mm(SHARED_DATA)
    with E.attitude("runtime"):
        assert E.xio_loop_mm(SHARED_DATA)[0] == pytest.approx(total, abs=1e-9)
    with E.attitude("gated kp 0.5"):
        _, _, gated_vertical = E.xio_loop_mm(SHARED_DATA)
    assert vertical > 100.0  # the runtime's loop climbs (measured 158 mm)
    assert gated_vertical < vertical - 20.0  # measured 123 mm


def test_reference_free_sums_the_pyshoe_loops_and_the_level_walks_drift():
    import pandas as pd

    rt = E.RR.RUNTIME_DEFAULT
    rows = [
        ("pyshoe-vicon", "a", rt, 100.0, np.nan),
        ("pyshoe-vicon", "b", rt, 50.0, np.nan),
        ("pyshoe-vicon", "ALL", rt, np.nan, np.nan),
        ("pyshoe-vicon", "a", "gaitmap RTS-Kalman", 7.0, np.nan),
        ("gaitmap-healthy", "left", rt, np.nan, -300.0),
        ("gaitmap-healthy", "right", rt, np.nan, 200.0),
        ("ximu", "straightLine", rt, np.nan, -10.0),
        ("ximu", "spiralStairs", rt, np.nan, 5000.0),  # stairs: not a level walk
    ]
    table = pd.DataFrame(rows, columns=["dataset", "recording", "method", "loop_mm", "vdrift_mm"])
    assert E.reference_free(table) == {"pyshoe loops mm": 150, "level drift mm": 510}
    empty = E.reference_free(table[table.dataset == "ximu"].iloc[1:])
    assert np.isnan(empty["pyshoe loops mm"]) and np.isnan(empty["level drift mm"])
