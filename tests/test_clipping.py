"""Clipped gyroscope peaks restored (pipeline.clipping): a closed-form peak, a real walk
cut at a full scale against its uncut self, the simulator's narrow-range device against
the same walk unclipped, and the runtime and the twin integrating the same restored
rate."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from conftest import shared_file
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import pipeline.process as process_mod
from calib.layout import build_leg
from pipeline.clipping import FULL_SCALES_DEG_S, clipped, restore_clipped
from pipeline.constants import DEG2RAD
from pipeline.process import process_leg
from pipeline.sim import DeviceParams, SubjectParams, TrialConfig, simulate_trial

FS = 200.0


def _peaks(n_peaks=6, width=30, height_deg_s=420.0, period=200):
    """Parabolic rate peaks on the y axis (deg/s -> rad/s), ``period`` samples apart."""
    g = np.zeros((n_peaks * period, 3))
    u = np.arange(-width, width + 1) / width
    for k in range(n_peaks):
        c = k * period + period // 2
        g[c - width : c + width + 1, 1] = height_deg_s * (1 - u**2)
    return g * DEG2RAD


def test_a_parabolic_peak_cut_at_a_full_scale_is_restored_exactly():
    g = _peaks()
    cut = np.clip(g, -300 * DEG2RAD, 300 * DEG2RAD)  # 300 deg/s is a full scale
    assert clipped(cut, FS, FULL_SCALES_DEG_S, DEG2RAD).sum() > 0
    out = restore_clipped(cut, FS)
    np.testing.assert_allclose(out, g, atol=1e-9)
    assert out is not cut and np.array_equal(cut, np.clip(g, -300 * DEG2RAD, 300 * DEG2RAD))


def test_a_rate_that_does_not_clip_is_returned_unchanged():
    g = _peaks(height_deg_s=420.0)  # a peak of 420 deg/s repeated: no full scale near it
    assert restore_clipped(g, FS) is g
    once = np.clip(_peaks(n_peaks=2), -300 * DEG2RAD, 300 * DEG2RAD)  # cut only twice
    assert restore_clipped(once, FS) is once


def test_a_run_at_the_recording_edge_is_left_as_it_is():
    g = _peaks()
    cut = np.clip(g, -300 * DEG2RAD, 300 * DEG2RAD)
    edge = np.vstack([cut[100:], cut[:100]])  # the first peak now straddles the start
    out = restore_clipped(edge, FS)
    first_run = np.flatnonzero(np.abs(edge[:, 1]) >= 0.995 * edge[:, 1].max())
    assert first_run[0] == 0
    k = np.argmax(np.diff(first_run) > 1)  # the end of the run at the start
    np.testing.assert_array_equal(out[: first_run[k] + 1], edge[: first_run[k] + 1])
    assert out[:, 1].max() > 400 * DEG2RAD  # the inner runs restored


def test_a_real_walk_cut_at_300_deg_s_gets_most_of_its_lost_angle_back():
    """The pyshoe walk 2017-11-22-11-50-42 never reaches its sensor's range (peaks
    308-390 deg/s); cut at 300 deg/s it loses 25 degrees over 21 runs, of which the
    restoration gives back 64 % (measured), its remaining error 9 degrees."""
    path = shared_file("pyshoe-vicon/2017-11-22-11-50-42.csv")
    g = pd.read_csv(path).filter(like="gyr").to_numpy()
    cut = np.clip(g, -300 * DEG2RAD, 300 * DEG2RAD)
    at = np.abs(g) > 300 * DEG2RAD
    lost = np.abs(g - cut)[at].sum() / FS
    out = restore_clipped(cut, FS)
    back = (np.abs(out) - np.abs(cut))[at].sum() / FS
    err = np.abs(out - g)[at].sum() / FS
    assert math.degrees(lost) > 20
    assert back > 0.5 * lost and err < 0.5 * lost
    near = np.abs(cut) >= 0.995 * 300 * DEG2RAD  # at the ceiling, within its tolerance
    assert np.array_equal(out[~near], cut[~near])  # nothing else touched


@pytest.fixture(scope="module")
def narrow_range_walk():
    """A simulated walk whose gyroscope range (250 deg/s) clips every swing, and the same
    walk recorded without a range."""
    subject = SubjectParams("H")
    cfg = TrialConfig(noise=False, device_errors=True)
    dev = replace(DeviceParams.perfect(device_id="L"), gyr_range_rad_s=math.radians(250.0))
    sim = simulate_trial(subject, {"left": dev, "right": dev}, cfg, np.random.default_rng(3))
    free = simulate_trial(
        subject,
        {"left": DeviceParams.perfect(device_id="L")} | {"right": dev},
        cfg,
        np.random.default_rng(3),
    )
    return sim.trial.left, free.trial.left


def test_the_runtime_reads_a_clipped_walk_closer_to_the_unclipped_one(
    narrow_range_walk, monkeypatch
):
    leg, free = narrow_range_walk
    fs = leg.fs_nominal_hz
    ref = process_leg(free.acc_m_s2, free.gyr_rad_s, fs).strides
    res = process_leg(leg.acc_m_s2, leg.gyr_rad_s, fs)
    assert any("gyroscope clipped" in w for w in res.warnings)
    flagged = sum("gyro_saturated" in f for f in res.strides.flags)
    assert flagged >= res.strides.n // 2  # the flag stays: the restoration is partial
    monkeypatch.setattr(process_mod, "restore_clipped", lambda x, fs: x)
    raw = process_leg(leg.acc_m_s2, leg.gyr_rad_s, fs).strides
    assert res.strides.n == raw.n == ref.n
    d_restored = np.nanmean(np.abs(res.strides.length_horizontal_m - ref.length_horizontal_m))
    d_raw = np.nanmean(np.abs(raw.length_horizontal_m - ref.length_horizontal_m))
    assert d_restored < 0.5 * d_raw, (d_restored, d_raw)


def test_the_twin_integrates_the_restored_rate(narrow_range_walk):
    leg, _ = narrow_range_walk
    fs = leg.fs_nominal_hz
    res = process_leg(leg.acc_m_s2, leg.gyr_rad_s, fs)
    data = build_leg(leg.acc_m_s2, leg.gyr_rad_s, fs, process_mod.DEFAULTS, result=res)
    n = leg.n_samples
    np.testing.assert_array_equal(data.gyr_rad_s[:n], restore_clipped(leg.gyr_rad_s, fs))
    assert not np.array_equal(data.gyr_rad_s[:n], leg.gyr_rad_s)


def test_a_sensor_stuck_at_its_range_is_not_extrapolated():
    g = _peaks()
    cut = np.clip(g, -300 * DEG2RAD, 300 * DEG2RAD)
    stuck = cut.copy()
    stuck[520:640, 1] = stuck[:, 1].max()  # 120 samples (0.6 s) at the ceiling
    out = restore_clipped(stuck, FS)
    np.testing.assert_array_equal(out[520:640, 1], stuck[520:640, 1])
    np.testing.assert_allclose(out[:400], g[:400], atol=1e-9)  # the peaks before: restored


def test_a_restored_peak_is_capped_at_twice_the_ceiling():
    g = _peaks(height_deg_s=3000.0, width=20)  # a run of 0.19 s; the parabola: 3000 deg/s
    cut = np.clip(g, -300 * DEG2RAD, 300 * DEG2RAD)
    out = restore_clipped(cut, FS)
    assert out[:, 1].max() == pytest.approx(2 * cut[:, 1].max())


@settings(max_examples=80, deadline=None)
@given(
    x=hnp.arrays(
        np.float64,
        st.tuples(st.integers(0, 40), st.integers(1, 4)),
        elements=st.floats(allow_nan=True, allow_infinity=True, width=64),
    )
)
def test_column_extremes_and_largest_magnitude_are_numpys(x):
    """The compiled extremes against numpy's ``max``/``min`` per column and
    ``np.abs(x).max(initial=0)``, nan and infinities included."""
    from pipeline.clipping import _largest_magnitude, column_extremes

    if x.shape[0] == 0:
        assert _largest_magnitude(None) == 0.0
        return
    hi, lo = column_extremes(x)
    assert np.array_equal(hi, x.max(axis=0), equal_nan=True)
    assert np.array_equal(lo, x.min(axis=0), equal_nan=True)
    want = np.abs(x).max(initial=0.0)
    got = _largest_magnitude((hi, lo))
    assert got == want or (np.isnan(got) and np.isnan(want))
