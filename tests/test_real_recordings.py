"""The reference side of experiments/real_recordings.py on the real data (closed checks),
and its stride matching on synthetic intervals."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tests.conftest import SHARED_DATA, experiment, shared_file

R = experiment("real_recordings", "real_recordings_harness")
PYSHOE = (
    pd.read_csv(SHARED_DATA / "pyshoe-vicon" / "manifest.csv")["trial"].tolist()
    if (SHARED_DATA / "pyshoe-vicon" / "manifest.csv").exists()
    else ["(pyshoe-vicon absent)"]
)


@pytest.mark.parametrize("trial", PYSHOE)
def test_pyshoe_reference_strides_are_plausible_and_from_the_annotations(trial):
    shared_file(f"pyshoe-vicon/{trial}_stance_ends.csv")
    ref, ref_loop = R.pyshoe_reference(SHARED_DATA, trial)
    ends = pd.read_csv(SHARED_DATA / "pyshoe-vicon" / f"{trial}_stance_ends.csv")
    assert ref.n == len(ends) - 1  # two successive stance ends bound one stride
    ok = np.isfinite(ref.length_m)
    assert ok.mean() > 0.9
    # the first stride starts from standing: a half stride, the rest are walking strides
    assert (ref.length_m[ok] > 0.05).all() and (ref.length_m[ok] < 2.5).all()
    walking = ref.length_m[ok][1:-1]
    assert np.median(walking) > (0.55 if trial == "2017-11-22-11-49-03" else 0.9)
    assert ((walking > 0.3) & (walking < 2.5)).mean() > 0.9
    # matching bounds lie inside the strides' stances, in order
    assert (ref.start < ref.end).all() and (np.diff(ref.start) > 0).all()
    e = ends["i_stance_end"].to_numpy()
    assert (ref.start <= e[:-1]).all() and (ref.end <= e[1:]).all()
    assert ref_loop < 0.1  # every walk ends within 0.1 m of where it started


def test_neura_reference_has_the_readmes_7_left_and_6_right_intervals():
    shared_file("neura-sparse-sample/step-detect/S02-Trial-Walk-1-revStepDetect.csv")
    left, right = R.neura_reference(SHARED_DATA, "left"), R.neura_reference(SHARED_DATA, "right")
    assert (left.n, right.n) == (7, 6)
    for ref in (left, right):
        assert (ref.length_m > 0.1).all() and (ref.length_m < 2.0).all()
        assert (ref.start < ref.end).all() and ref.end[-1] <= 954
    # the left foot starts and ends the walk: half strides from and to standing
    assert left.length_m[0] < 0.9 and left.length_m[-1] < 0.9
    assert (left.length_m[1:-1] > 1.0).all()
    # the right foot's short one is the turn; its others are full strides
    assert (right.length_m < 0.9).sum() == 1 and (np.sort(right.length_m)[1:] > 1.0).all()


def test_neura_reference_gives_each_strides_turn_and_its_length_at_the_toe():
    shared_file("neura-sparse-sample/vicon/S02-Trial-Walk-1.csv")
    for side in ("left", "right"):
        ref = R.neura_reference(SHARED_DATA, side)
        assert ref.turn_deg.shape == ref.toe_length_m.shape == ref.length_m.shape
        # straight, turn about, straight back: the foot's turns add up to half a circle
        assert 150.0 < abs(ref.turn_deg.sum()) < 210.0
        straight = np.abs(ref.turn_deg) <= R.TURN_DEG
        assert 3 <= straight.sum() < ref.n
        # on a straight stride the toe travels as far as the ankle; on a turn it does not
        np.testing.assert_allclose(ref.toe_length_m[straight], ref.length_m[straight], atol=0.03)
        assert np.abs(ref.toe_length_m - ref.length_m)[~straight].max() > 0.1


def test_pooled_rows_add_a_straight_row_where_turns_are_known():
    strides = pd.DataFrame(
        {
            "group": ["g"] * 3,
            "mount": ["foot"] * 3,
            "method": [R.RUNTIME_DEFAULT] * 3,
            "imu_m": [1.0, 1.1, 0.5],
            "ref_m": [1.0, 1.0, 0.25],
            "stride_flags": ["", "", "turn"],
            "ref_turn_deg": [5.0, -10.0, 170.0],
        }
    )
    rows = {r["dataset"]: r for r in R.pooled_rows(strides)}
    assert rows["g"]["n_matched"] == 3 and rows["g straight"]["n_matched"] == 2
    assert rows["g straight"]["mean_pct"] == pytest.approx(5.0)


def test_gaitmap_borders_and_the_xio_loop_closes():
    shared_file("gaitmap-healthy/stride_borders_sample_ic_stride.csv")
    for side in ("left", "right"):
        b = R.gaitmap_borders(SHARED_DATA, side)
        assert b.n == 7 and np.isnan(b.length_m).all()
        assert ((b.end - b.start) / 102.4 > 0.9).all() and ((b.end - b.start) / 102.4 < 1.4).all()
    path = shared_file("xio-gait-tracking/short_walk.csv")
    # x-io's algorithm as the script runs it closes the loop to x-io's 82 mm
    assert abs(R.xio_raw_rows_loop_mm(path) - 82.0) < 10.0


def test_neura_shank_pivot_radius_from_the_sensors_own_data():
    """The 'LowLeg' sensors turn about a point 0.10 m away in stance, the 'LowLeg2' ones
    about one 0.27-0.30 m away: which of them sits near the ankle is the other way round
    from the README's description."""
    serials = pd.read_csv(shared_file("neura-sparse-sample/rawimu/serials.csv")).set_index(
        "segment"
    )
    flags = pd.read_csv(
        SHARED_DATA / "neura-sparse-sample" / "step-detect" / "S02-Trial-Walk-1-revStepDetect.csv"
    )
    radius = {}
    for seg in ("L_LowLeg", "L_LowLeg2", "R_LowLeg", "R_LowLeg2"):
        rows = np.flatnonzero(flags["stepL" if seg[0] == "L" else "stepR"]) + 1119
        path = SHARED_DATA / "neura-sparse-sample" / "rawimu" / serials.loc[seg, "raw_file"]
        radius[seg], share = R.pivot_radius_fit(path, rows)
        assert share > 0.4
    for side in "LR":
        assert 0.07 < radius[f"{side}_LowLeg"] < 0.14 < 0.22 < radius[f"{side}_LowLeg2"] < 0.35


def test_match_by_overlap_is_one_to_one_and_counts_the_rest():
    ref = R.Reference(
        np.array([0.0, 100.0, 200.0, 300.0]),
        np.array([100.0, 200.0, 300.0, 400.0]),
        np.ones(4),
        "synthetic",
    )
    # shifted by a quarter, one split in two, one far away
    imu_s = np.array([25.0, 125.0, 225.0, 260.0, 900.0])
    imu_e = np.array([125.0, 225.0, 260.0, 325.0, 1000.0])
    j = R.match(imu_s, imu_e, ref)
    assert j.tolist() == [0, 1, -1, 2, -1]  # the larger half keeps stride 2
    assert R.match(imu_s[:0], imu_e[:0], ref).size == 0
    assert (R.match(imu_s, imu_e, R.Reference(*(np.zeros(0),) * 3, "none")) == -1).all()


def test_xio_algorithm_at_rest_stays_put():
    n = 2000
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1))
    pos = R.xio_gait_tracking(acc, np.zeros((n, 3)), 200.0)
    assert pos.shape == (n, 3) and np.abs(pos).max() < 1e-9
