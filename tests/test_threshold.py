"""The stance threshold raised where a recording's stances need it (pipeline.threshold):
closed-form cycles, the real recordings it must leave alone and the one it must fix, and
who may raise it (the defaults, not a threshold given or fitted)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.calibration import FittedValue
from pipeline.io import read_imu
from pipeline.mounts import MountSettings, mount_params
from pipeline.process import process_leg, stance_threshold
from pipeline.threshold import (
    MARGIN,
    MAX_FACTOR,
    QUANTILE,
    cycle_minima,
    gait_period,
    raised_threshold,
)
from tests.conftest import device_calibration, shared_file

FS = 100.0


def _cycles(minima: list[float], period_s: float = 1.1, rest_s: float = 0.0):
    """A stance signal and a rate with one cycle per entry of ``minima``: the rate a
    swing bump of 300 deg/s over 40 % of the cycle, the stance signal 3 m/s^2 in swing,
    falling to the cycle's minimum in its stance; ``rest_s`` of stillness first."""
    p = int(period_s * FS)
    u = np.arange(p) / p
    swing = np.clip(np.sin(np.pi * (u - 0.5) / 0.4), 0.0, None) * ((u > 0.5) & (u < 0.9))
    rate, mag = [], []
    for m in minima:
        rate.append(np.deg2rad(300.0) * swing + np.deg2rad(20.0))
        stance = m + (3.0 - m) * np.clip(np.abs(u - 0.25) / 0.25, 0.0, 1.0) ** 2
        mag.append(np.where(u < 0.5, stance, 3.0))
    r0 = int(rest_s * FS)
    rate = np.concatenate([np.zeros(r0), *rate])
    mag = np.concatenate([np.full(r0, 0.01), *mag])
    gyr = np.column_stack([np.zeros_like(rate), np.zeros_like(rate), rate])
    return mag, gyr


def test_the_period_is_the_cycle_of_the_rate():
    for period in (0.95, 1.1, 1.6, 2.2):
        _, gyr = _cycles([0.1] * 12, period)
        assert gait_period(gyr, FS) == pytest.approx(period, abs=0.021)


def test_each_window_of_one_period_holds_one_cycles_quietest_sample():
    minima = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]
    mag, gyr = _cycles(minima, 1.1)
    got = cycle_minima(mag, gyr, FS, 1.1)
    assert np.allclose(np.sort(got), minima, atol=0.02)
    # started half a cycle late: still one minimum per full window
    got = cycle_minima(mag[55:], gyr[55:], FS, 1.1)
    assert got.size == len(minima) - 1
    # rest windows do not count
    mag, gyr = _cycles(minima, 1.1, rest_s=5.5)
    assert cycle_minima(mag, gyr, FS, 1.1).size == len(minima)


def test_raised_to_the_margin_over_the_quantile_where_a_stance_is_missed():
    minima = [0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75]
    mag, gyr = _cycles(minima)
    up = raised_threshold(mag, gyr, FS, 0.49)
    assert up.raised
    assert up.n_cycles == 10 and up.n_above == 6
    want = MARGIN * np.quantile(cycle_minima(mag, gyr, FS, up.period_s), QUANTILE)
    assert up.threshold_m_s2 == pytest.approx(want)
    assert up.threshold_m_s2 > max(minima)


def test_left_alone_where_every_stance_is_found_or_there_is_too_little():
    mag, gyr = _cycles([0.30, 0.35, 0.40, 0.45, 0.48] * 2)  # 1.5 x q90 > 0.49, none missed
    up = raised_threshold(mag, gyr, FS, 0.49)
    assert not up.raised and up.threshold_m_s2 == 0.49 and up.n_above == 0
    mag, gyr = _cycles([0.8, 0.9])  # two cycles: too few to judge
    assert not raised_threshold(mag, gyr, FS, 0.49).raised
    mag, gyr = _cycles([5.0] * 10)  # never more than MAX_FACTOR times
    assert raised_threshold(mag, gyr, FS, 0.49).threshold_m_s2 == pytest.approx(MAX_FACTOR * 0.49)
    still = np.zeros((2000, 3))
    assert not raised_threshold(np.full(2000, 0.9), still, FS, 0.49).raised


def _gaitmap_ms(side: str):
    path = shared_file(f"gaitmap-ms/imu_sample_ms_{side}.csv")
    return read_imu(path, side=side, fs_nominal_hz=102.4)


def test_the_gaitmap_ms_feet_get_their_stances_back():
    """gaitmap's MS sample: at 0.49 m/s^2 the stance signal stays above the threshold in
    most gait cycles (measured: right leg 7 strides, 3 without a stance, the walk 296 m
    from its start); raised, nearly every stride has its stance."""
    for side, before_max in (("left", 40), ("right", 10)):
        rec = _gaitmap_ms(side)
        fixed = mount_params("foot").replace(threshold_raise=False)
        old = process_leg(rec.acc_m_s2, rec.gyr_rad_s, 102.4, fixed)
        new = process_leg(rec.acc_m_s2, rec.gyr_rad_s, 102.4, mount_params("foot"))
        assert old.stationary_threshold_m_s2 == fixed.stationary_threshold_m_s2
        assert new.stationary_threshold_m_s2 > 2 * fixed.stationary_threshold_m_s2
        assert new.stationary_threshold_m_s2 == pytest.approx(
            stance_threshold(rec.acc_m_s2, rec.gyr_rad_s, 102.4, mount_params("foot"))
        )
        assert old.strides.n < before_max
        assert new.strides.n > 60
        no_stance = sum("no_stance" in f for f in new.strides.flags)
        assert no_stance <= 2
        assert any("stance threshold raised" in w for w in new.warnings)


@pytest.mark.parametrize(
    "rel, mount",
    [
        ("neura-sparse-sample/imu/S02-Trial-Walk-1-L_Foot.csv", "foot"),
        ("neura-sparse-sample/imu/S02-Trial-Walk-1-R_LowLeg.csv", "shank"),
        ("neura-sparse-sample/imu/S02-Trial-Walk-1-L_LowLeg2.csv", "shank"),
        ("pyshoe-vicon/2017-11-22-11-50-42.csv", "foot"),
        ("pyshoe-vicon/2017-11-22-11-49-03.csv", "foot"),
    ],
)
def test_recordings_whose_stances_are_all_found_keep_the_default(rel, mount):
    kw = {"fs_nominal_hz": 200.0} if rel.startswith("pyshoe") else {}
    rec = read_imu(shared_file(rel), **kw)
    fs = 200.0 if kw else 100.0
    p = mount_params(mount)
    assert stance_threshold(rec.acc_m_s2, rec.gyr_rad_s, fs, p) == p.stationary_threshold_m_s2


def test_a_threshold_given_or_fitted_is_used_as_it_is():
    rec = _gaitmap_ms("right")
    given = MountSettings(stationary_threshold_m_s2=0.49).params("foot")
    assert not given.threshold_raise
    r = process_leg(rec.acc_m_s2, rec.gyr_rad_s, 102.4, given)
    assert r.stationary_threshold_m_s2 == 0.49
    assert not MountSettings(defaults="seed").params("foot").threshold_raise
    assert mount_params("shank").threshold_raise and mount_params("foot").threshold_raise
    cal = device_calibration("dev", "right", 102.4, 1.0)
    cal = dataclasses.replace(
        cal, wearers={"S": {"right": {"stationary_threshold_m_s2": FittedValue(0.6, 0.01)}}}
    )
    p, _ = cal.leg_params(subject="S", side="right", device="dev", base=mount_params("foot"))
    assert p.stationary_threshold_m_s2 == 0.6 and not p.threshold_raise
    p, _ = cal.leg_params(subject="T", side="right", device="dev", base=mount_params("foot"))
    assert p.threshold_raise  # no fitted threshold for this wearer: the default, raised


def test_the_fit_starts_each_leg_where_the_runtime_would_decide_its_stance():
    pytest.importorskip("jax")
    from calib.calibrate.params import make_params
    from calib.calibrate.spec import CalibrationSpec, LegInput
    from pipeline.types import Trial

    rec = dataclasses.replace(_gaitmap_ms("right"), device="dev", mount="foot")
    legs = [LegInput(Trial("S", "T1", right=rec), rec, 102.4, "nominal", None)]
    params, _, notes = make_params(legs, CalibrationSpec({"mocap": 1.0}))
    thr = next(p for p in params if p.kind == "threshold")
    want = stance_threshold(rec.acc_m_s2, rec.gyr_rad_s, 102.4, mount_params("foot"))
    assert thr.init == pytest.approx(want) and want > 0.49
    assert any("raised for its recordings' stances" in n for n in notes)
    given = CalibrationSpec({"mocap": 1.0}, base=MountSettings(stationary_threshold_m_s2=0.49))
    params, _, _ = make_params(legs, given)
    assert next(p for p in params if p.kind == "threshold").init == 0.49
