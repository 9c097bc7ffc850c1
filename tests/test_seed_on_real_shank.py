"""The seed's plain zero-velocity update on the real shanks (experiments/seed_on_real_shank.py).

Checks the direction of the finding on ``../shared/data/neura-sparse-sample`` (skipped when
absent), with margins from the measured values (straight strides, 0.05 g, the seed's
algorithm as written): the low sensors (about 0.10 m above the ankle pivot) under-read by
4.9 and 5.2 %, the mid-shank ones (0.27-0.30 m) by 18.0 and 20.9 %; the pivot update on the
same strides by -0.1 to +1.4 %; in the detected stance the shank turns at 38-46 deg/s.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import SHARED_DATA, experiment, shared_file

E = experiment("seed_on_real_shank")


@pytest.fixture(scope="module")
def shanks():
    shared_file("neura-sparse-sample/rawimu/serials.csv")
    return {sh.segment: sh for sh in E.load_shanks(SHARED_DATA)}


@pytest.fixture(scope="module")
def seed_runs(shanks):
    return {seg: E.run_seed(sh, E.SEED_AS_WRITTEN) for seg, sh in shanks.items()}


def test_the_sensor_places_are_low_and_mid_shank(shanks):
    # fitted to each sensor's own stance data, and independently from the markers
    for side in "LR":
        low, mid = shanks[f"{side}_LowLeg"], shanks[f"{side}_LowLeg2"]
        assert low.height_fit_m < 0.15 < 0.22 < mid.height_fit_m
        assert low.height_markers_m < 0.15 < 0.22 < mid.height_markers_m


def test_plain_zupt_under_reads_a_real_mid_shank_far_beyond_the_seeds_range(seed_runs):
    for side in "LR":
        low, n_low = E.error(seed_runs[f"{side}_LowLeg"])[0::2]
        mid, n_mid = E.error(seed_runs[f"{side}_LowLeg2"])[0::2]
        assert n_low >= 3 and n_mid >= 3
        # low on the shank: an under-read of the seed's size (measured 4.9 and 5.2 %)
        assert -9.0 < low < -1.0
        # at mid-shank: more than 10 % (measured 18.0 and 20.9 %), beyond the seed's 5.7 %
        assert mid < -10.0
        # the higher sensor loses more (measured 13.1 and 15.7 points more)
        assert mid < low - 7.0


def test_the_under_read_is_the_sensors_motion_in_stance(shanks, seed_runs):
    """In the detected stance the shank turns and the sensor moves; holding that motion
    as omega x r instead of zero (the pivot update) removes the under-read."""
    vicon = E._vicon(SHARED_DATA)
    kin = {seg: E.stance_kinematics(sh, seed_runs[seg], vicon) for seg, sh in shanks.items()}
    for k in kin.values():
        assert k["gyr_in_stance_deg_s"] > 20.0  # measured 38-46 deg/s
        assert 0.1 < k["stance_share_of_stride"] < 0.45  # measured 0.22-0.30
        # the markers' speed of the sensor point and |omega| r agree within 40 %
        assert 0.6 < k["speed_omega_r_m_s"] / k["speed_markers_m_s"] < 1.4
        # the plain update on the markers' own motion under-reads as well (-10.5 to -31.9 %),
        # while the same integration holding their stance velocity returns the reference
        # (measured -2.8 to +0.1 %)
        assert k["zupt_on_truth_pct"] < -5.0
        assert abs(k["zupt_markers_velocity_pct"]) < 4.5
    for side in "LR":
        assert (
            kin[f"{side}_LowLeg2"]["speed_markers_m_s"]
            > 1.5 * (kin[f"{side}_LowLeg"]["speed_markers_m_s"])
        )
    for sh in shanks.values():
        mean, _, n = E.error(E.run_seed(sh, E.PIVOT))
        assert n >= 3 and abs(mean) < 3.5  # measured -0.1 to +1.4 %


def test_the_under_read_grows_with_the_threshold(shanks):
    # --defaults seed (the rate gate keeps the swing out of stance at high thresholds):
    # averaged over the four sensors, measured -7.5 % at 0.02 g and -13.2 % at 0.1 g
    at = {
        thr: np.mean(
            [
                E.error(
                    E.run_seed(sh, E.SEED_GAITCAL.replace(stationary_threshold_m_s2=thr * E.G))
                )[0]
                for sh in shanks.values()
            ]
        )
        for thr in (0.02, 0.1)
    }
    assert at[0.1] < at[0.02] - 2.5


def test_no_seed_like_plain_setting_reaches_the_seeds_range_at_mid_shank(shanks):
    """Low thresholds under-read least; none of them (either reading) comes within 10 %
    at mid-shank where it measures the straight strides (measured: 16.2 % at best over
    the experiment's whole search)."""
    for thr in (0.02, 0.03, 0.05):
        for params in E.READINGS.values():
            p = params.replace(stationary_threshold_m_s2=thr * E.G)
            worst, measured = 0.0, True
            for side in "LR":
                mean, _, n = E.error(E.run_seed(shanks[f"{side}_LowLeg2"], p))
                measured &= n >= E.MIN_STRAIGHT
                worst = max(worst, abs(mean)) if np.isfinite(mean) else worst
            if measured:
                assert worst > 10.0, (thr, params)


def test_the_verdict_names_its_settings_and_the_range(tmp_path):
    s = E.pd.DataFrame(
        [
            {**dict.fromkeys(E.SEARCH, 0.05), "gate_deg_s": None, "ahrs": "mahony"}
            | {"filter_edge": "matlab", "stride_point": "contact"}
            | {"segment": seg, "mean_pct": m, "sd_pct": sd, "n": n}
            for seg, m, sd, n in (
                ("L_LowLeg", -3.0, 1.0, 3),
                ("R_LowLeg", -5.0, 2.0, 4),
                ("L_LowLeg2", -18.0, 2.0, 3),
                ("R_LowLeg2", -6.0, 2.0, 2),  # too few straight strides: not a candidate
            )
        ]
    )
    v = E.verdict_by_place(s).set_index("place")
    assert v.loc["low (LowLeg)", "inside_seed_range"] == 1
    assert v.loc["mid (LowLeg2)", "settings"] == 0
    assert E.in_seed_range(-5.7, 2.7) and not E.in_seed_range(-0.3, 1.0)
    assert not E.in_seed_range(-3.0, 2.8)


def test_the_experiment_skips_with_a_reason_without_the_data(tmp_path, capsys):
    assert E.main(["--data", str(tmp_path)]) == 0
    assert "skipped: neura-sparse-sample not found" in capsys.readouterr().out
