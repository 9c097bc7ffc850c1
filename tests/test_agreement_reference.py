"""Mocap reference geometry and mocap events on synthetic marker data built here.

A rigid four-marker plate follows a known smooth path and attitude; the tests occlude
markers, cut gaps, and check the reference point, its orientation, what is filled and
what is excluded, against the known motion. The rigid fit is checked against
``scipy.spatial.transform.Rotation.align_vectors``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from pipeline.agreement.mocap_events import mocap_contacts, plate_angular_rate
from pipeline.agreement.reference import (
    FILLED,
    MAX_GAP_S,
    MISSING,
    REBUILT,
    SEEN,
    captured,
    kabsch,
    plate_track,
    sample_track,
)
from pipeline.errors import InputError
from pipeline.types import MocapRecording

FS = 100.0
H = 0.04
#: markers in the plate frame, centred: their mean is the plate centre
PLATE = np.array([[H, H, 0.0], [-H, H, 0.0], [-H, -H, 0.0], [H, -H, 0.0]])
NAMES = ("L_P1", "L_P2", "L_P3", "L_P4")
T_STRIDE = 1.1
V_WALK = 1.2


def motion(t):
    """Plate centre and attitude: walking along +x with a swing-like oscillation.

    The sagittal angle (about -y, the swing sense for a walk along +x with z up) is
    ``A sin(2 pi t / T)``, so its rate peaks at ``t = k T`` and falls through zero at
    ``k T + T / 4``; the forward speed ``V (1 + cos(2 pi t / T))`` peaks with it at twice
    the walking speed (the swing), as a leg's does.
    """
    w = 2 * np.pi / T_STRIDE
    x = V_WALK * t + V_WALK / w * np.sin(w * t)
    pos = np.column_stack([x, 0.1 + 0.01 * np.sin(w * t), 0.35 + 0.02 * np.cos(w * t)])
    theta = 0.6 * np.sin(w * t)
    rot = Rotation.from_rotvec(
        np.column_stack([0.05 * np.sin(w * t), -theta, 0.03 * np.cos(w * t)])
    )
    return pos, rot


def mocap(t, noise_m=0.0, seed=0):
    pos, rot = motion(t)
    mk = pos[:, None, :] + np.stack([rot.apply(p) for p in PLATE], axis=1)
    if noise_m:
        mk = mk + noise_m * np.random.default_rng(seed).standard_normal(mk.shape)
    return MocapRecording(
        positions_m=mk, marker_names=NAMES, fs_hz=FS, time_s=t, source="synthetic.csv"
    )


def with_nan(rec, frames, markers):
    p = np.array(rec.positions_m)
    p[np.ix_(np.atleast_1d(frames), np.atleast_1d(markers))] = np.nan
    return MocapRecording(
        positions_m=p,
        marker_names=rec.marker_names,
        fs_hz=rec.fs_hz,
        time_s=rec.time_s,
        source=rec.source,
    )


T = np.arange(0, 6.0, 1 / FS)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-np.pi, np.pi), min_size=3, max_size=3),
    st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    st.integers(0, 2**31 - 1),
)
def test_kabsch_recovers_a_rigid_transform_like_scipy(rotvec, shift, seed):
    r = Rotation.from_rotvec(rotvec)
    body = np.random.default_rng(seed).normal(0, 0.05, (5, 3))
    obs = r.apply(body) + np.asarray(shift)
    rk, tk = kabsch(body, obs[None])
    assert np.linalg.det(rk[0]) == pytest.approx(1.0)
    ref, _ = Rotation.align_vectors(obs - obs.mean(0), body - body.mean(0))
    assert np.allclose(rk[0], ref.as_matrix(), atol=1e-9)
    assert np.allclose(rk[0] @ body.T + tk[0][:, None], obs.T, atol=1e-9)


def test_seen_frames_give_the_marker_mean_and_the_true_orientation():
    rec = mocap(T)
    tr = plate_track(rec, NAMES)
    pos, rot = motion(T)
    assert (tr.status == SEEN).all()
    assert np.allclose(tr.position_m, rec.positions_m.mean(axis=1), atol=1e-12)
    assert np.allclose(tr.position_m, pos, atol=1e-12)
    # the template frame is the plate frame turned by one constant rotation C:
    # R_track(t) = R(t) C
    rel = rot.inv() * Rotation.from_matrix(tr.rotation)
    assert np.ptp(rel.as_rotvec(), axis=0).max() < 1e-9
    assert tr.rigidity_rms_m < 1e-9


def test_one_occluded_marker_is_rebuilt_as_a_rigid_body():
    frames = np.arange(150, 260)
    rec = with_nan(mocap(T), frames, [2])
    tr = plate_track(rec, NAMES)
    pos, _ = motion(T)
    assert (tr.status[frames] == REBUILT).all()
    assert np.abs(tr.position_m[frames] - pos[frames]).max() < 1e-9
    # the plain mean of the three visible markers would be off by a third of a diagonal
    naive = np.nanmean(rec.positions_m[frames], axis=1)
    assert np.linalg.norm(naive - pos[frames], axis=1).min() > 0.01


def test_rebuilt_point_with_marker_noise_stays_within_the_noise():
    frames = np.arange(100, 400)
    rec = with_nan(mocap(T, noise_m=0.0004), frames, [0])
    tr = plate_track(rec, NAMES)
    pos, _ = motion(T)
    err = np.linalg.norm(tr.position_m[frames] - pos[frames], axis=1)
    # four markers with 0.4 mm noise: the mean has 0.2 mm per axis; from three fitted
    # markers the centre is an extrapolation, a little worse but well under a mm
    assert np.sqrt(np.mean(err**2)) < 0.0008
    assert 0.0002 < tr.rigidity_rms_m < 0.0008


def test_short_gap_is_filled_long_gap_is_excluded_and_reported():
    short = np.arange(200, 206)  # 6 frames = 0.06 s <= MAX_GAP_S
    long_ = np.arange(350, 380)  # 30 frames = 0.3 s
    rec = with_nan(with_nan(mocap(T), short, [0, 1, 2, 3]), long_, [0, 1, 2])
    tr = plate_track(rec, NAMES)
    pos, _ = motion(T)
    assert (tr.status[short] == FILLED).all()
    assert np.abs(tr.position_m[short] - pos[short]).max() < 5e-4
    assert (tr.status[long_] == MISSING).all()
    assert tr.long_gaps == ((350, 379),)
    assert tr.long_gap_times_s()[0] == pytest.approx((3.5, 3.79))
    # intervals: clean, across the filled gap, across the excluded one, outside
    ok = captured(tr, np.array([1.0, 1.9, 3.0, -1.0, 5.5]), np.array([1.5, 2.2, 4.0, 0.5, 6.5]))
    assert ok.tolist() == [True, True, False, False, False]
    assert MAX_GAP_S == 0.1


def test_edges_outside_the_capture_are_missing_not_gaps():
    rec = with_nan(mocap(T), np.r_[np.arange(0, 50), np.arange(550, 600)], [0, 1, 2, 3])
    tr = plate_track(rec, NAMES)
    assert tr.long_gaps == ()
    assert (tr.status[:50] == MISSING).all() and (tr.status[550:] == MISSING).all()
    assert not captured(tr, np.array([0.3]), np.array([1.2]))[0]


def test_sample_track_between_frames_follows_the_path():
    tr = plate_track(mocap(T), NAMES)
    t = np.linspace(0.5, 5.5, 777)
    p, ok = sample_track(tr, t)
    assert ok.all()
    # a cubic spline through 100 Hz frames of a ~1 Hz motion: micrometres
    assert np.abs(p - motion(t)[0]).max() < 2e-5


def test_marker_missing_for_the_whole_trial_is_a_clear_error():
    rec = with_nan(mocap(T), np.arange(T.size), [3])
    with pytest.raises(InputError) as e:
        plate_track(rec, NAMES, where="trial S01/T01 left")
    msg = str(e.value)
    assert "synthetic.csv" in msg and "S01/T01 left" in msg and "'L_P4'" in msg
    assert "mocap_markers" in msg and "\n" not in msg


def test_unknown_marker_and_no_markers_are_clear_errors():
    with pytest.raises(InputError, match="no marker 'L_P9'"):
        plate_track(mocap(T), ("L_P1", "L_P2", "L_P9"))
    with pytest.raises(InputError, match="mocap_markers"):
        plate_track(mocap(T), ())


def test_plate_angular_rate_matches_the_known_rotation():
    tr = plate_track(mocap(T), NAMES)
    w = plate_angular_rate(tr)
    _, rot = motion(T)
    # lab-frame rate from the exact attitude by a fine central difference
    h = 1e-5
    _, rp = motion(T + h)
    _, rm = motion(T - h)
    w_true = (rp * rm.inv()).as_rotvec() / (2 * h)
    inner = slice(1, -1)
    # central differences over 20 ms of a motion at ~1 Hz: within a few per cent
    assert np.abs(w[inner] - w_true[inner]).max() < 0.03 * np.abs(w_true).max()


@pytest.mark.parametrize("noise_m", [0.0, 0.0004])
def test_events_at_the_end_of_swing_of_a_known_motion(noise_m):
    t = np.arange(0.5, 6.5, 1 / FS)  # starts between two mid-swing peaks
    rec = mocap(t, noise_m=noise_m)
    ev = mocap_contacts(plate_track(rec, NAMES))
    peaks = np.arange(0, 7) * T_STRIDE
    expected = (peaks + T_STRIDE / 4)[(peaks > t[0]) & (peaks + T_STRIDE / 4 < t[-1])]
    assert ev.n == expected.size
    # noise-free: the zero-phase filter keeps a sinusoid's zero crossings (the other
    # small rotation components tilt the axis by a few degrees: well under a ms). With
    # 0.4 mm marker noise on an 8 cm plate the low-passed rate has some 0.1-0.3 rad/s of
    # noise against a slope of ~20 rad/s^2 at the crossing: a few ms.
    tol = 0.001 if noise_m == 0 else 0.010
    assert np.abs(ev.times_s - expected).max() < tol
    assert np.abs(ev.stride_duration_s - T_STRIDE).max() < 2 * tol
    assert np.allclose(ev.direction, [1, 0, 0], atol=0.01)


def test_events_skip_across_an_excluded_gap():
    rec = with_nan(mocap(T), np.arange(260, 300), [0, 1, 2, 3])
    ev = mocap_contacts(plate_track(rec, NAMES))
    # no stride spans the two runs of frames
    assert ev.stride_duration_s.size == ev.n - 1 - int(np.any(np.diff(ev.run) > 0))
    assert np.all((ev.stride_start_s > 3.0) | (ev.stride_end_s < 2.6))


def test_a_still_plate_has_no_events():
    still = np.zeros(T.size)
    pos, rot = motion(still)
    mk = pos[:, None, :] + np.stack([rot.apply(p) for p in PLATE], axis=1)
    rec = MocapRecording(positions_m=mk, marker_names=NAMES, fs_hz=FS, time_s=T)
    ev = mocap_contacts(plate_track(rec, NAMES))
    assert ev.n == 0 and ev.notes
