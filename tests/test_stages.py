"""Closed-form tests of each runtime stage (pipeline/)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_file
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal
from scipy.spatial.transform import Rotation

from pipeline import quaternion as quat
from pipeline.constants import GRAVITY_M_S2, STANDARD_GRAVITY_M_S2
from pipeline.events import initial_contacts, jerkage
from pipeline.integration import earth_acceleration, integrate
from pipeline.orientation import estimate_orientation, mahony
from pipeline.stance import butter1, detect_stance, filtered_magnitude, runs
from pipeline.strides import extract_strides

FS = 256.0

unit_quats = (
    st.lists(st.floats(-1, 1), min_size=4, max_size=4)
    .filter(lambda v: np.linalg.norm(v) > 0.1)
    .map(lambda v: np.asarray(v) / np.linalg.norm(v))
)
vec3 = st.lists(st.floats(-100, 100), min_size=3, max_size=3).map(np.asarray)


@settings(max_examples=50, deadline=None)
@given(unit_quats, vec3)
def test_rotate_matches_scipy(q, v):
    expect = Rotation.from_quat(quat.to_scipy(q)).apply(v)
    np.testing.assert_allclose(quat.rotate(q, v), expect, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(unit_quats, unit_quats, vec3)
def test_product_composes_rotations(p, q, v):
    lhs = quat.rotate(quat.multiply(p, q), v)
    rhs = quat.rotate(p, quat.rotate(q, v))
    np.testing.assert_allclose(lhs, rhs, atol=1e-9)
    np.testing.assert_allclose(quat.rotate(quat.conjugate(q), quat.rotate(q, v)), v, atol=1e-9)


def test_shortest_arc():
    a = np.array([0.3, -0.2, 0.9])
    q = quat.shortest_arc(a, [0, 0, 1])
    np.testing.assert_allclose(quat.rotate(q, a / np.linalg.norm(a)), [0, 0, 1], atol=1e-12)


@pytest.mark.parametrize("kind,fc", [("low", 5.0), ("high", 0.001), ("low", 40.0)])
@pytest.mark.parametrize("fs", [100.0, 256.0, 399.1])
def test_butter1_equals_scipy(kind, fc, fs):
    b, a = butter1(fc, fs, kind)
    b2, a2 = signal.butter(1, 2 * fc / fs, kind)
    np.testing.assert_allclose(b, b2, rtol=1e-12)
    np.testing.assert_allclose(a, a2, rtol=1e-12)


def _static(n, q=None, noise=0.0, rng=None):
    """n samples of a sensor at rest with orientation q (sensor to earth)."""
    q = np.array([1.0, 0, 0, 0]) if q is None else q
    acc = np.tile(quat.rotate(quat.conjugate(q), [0, 0, GRAVITY_M_S2]), (n, 1))
    if noise:
        acc = acc + rng.normal(0, noise, acc.shape)
    return acc, np.zeros((n, 3))


def test_stance_on_rest_and_burst(rng):
    n = int(6 * FS)
    acc, _ = _static(n, noise=0.02, rng=rng)
    burst = slice(int(2 * FS), int(3 * FS))
    t = np.arange(burst.stop - burst.start) / FS
    acc[burst, 0] += 8.0 * np.sin(2 * np.pi * 2.0 * t)
    stance, info = detect_stance(acc, FS, 0.05 * STANDARD_GRAVITY_M_S2)
    r = runs(stance)
    assert r.shape[0] == 2  # rest, burst, rest
    assert r[0, 0] == 0 and r[-1, 1] == n
    assert abs(r[0, 1] - burst.start) < 0.1 * FS and abs(r[1, 0] - burst.stop) < 0.1 * FS
    assert info.magnitude_m_s2[: int(FS)].max() < 0.05


def test_rest_edge_mode_is_robust_when_recording_ends_moving(rng):
    """A walk-like signal that ends in motion: the 'rest' baseline still finds the rests."""
    n = int(8 * FS)
    acc, _ = _static(n, noise=0.05, rng=rng)
    t = np.arange(n) / FS
    moving = (np.sin(2 * np.pi * 0.5 * t) > 0) & (t > 1.0)  # 1 s moving, 1 s still ...
    acc[moving, 2] += 6.0 * np.sin(2 * np.pi * 3.0 * t[moving])
    acc[-20:, 2] += 5.0  # ... and a last, moving sample set
    stance_rest, _ = detect_stance(acc, FS, 0.05 * STANDARD_GRAVITY_M_S2, edge="rest")
    stance_ml, _ = detect_stance(acc, FS, 0.05 * STANDARD_GRAVITY_M_S2, edge="matlab")
    still = ~moving
    still[-int(0.3 * FS) :] = False
    # with the rest level, nearly every still sample is stance; MATLAB's padding puts the
    # baseline at the last (moving) sample and loses the rests
    assert stance_rest[still].mean() > 0.9
    assert stance_ml[still].mean() < 0.5


def test_edge_modes_on_real_ximu():
    """On the x-IMU straight walk (6-26 s) the padding of the seed's filter decides how many
    stances are found; the rest level gives the 13 contacts of the walk."""
    import pandas as pd

    path = shared_file("ximu-gait-tracking/straightLine_CalInertialAndMag.csv")
    df = pd.read_csv(path)
    acc = df.iloc[int(6 * FS) : int(26 * FS), 4:7].to_numpy() * STANDARD_GRAVITY_M_S2
    m = {e: filtered_magnitude(acc, FS, edge=e) for e in ("rest", "matlab", "scipy")}
    # at the opening rest: the rest level gives the rectified noise, MATLAB's 3-sample
    # padding a baseline off by most of the threshold (0.49 m/s^2)
    assert m["rest"][0] < 0.15
    assert m["matlab"][0] > 0.3
    n_runs = {e: runs(v < 0.05 * STANDARD_GRAVITY_M_S2).shape[0] for e, v in m.items()}
    assert n_runs["rest"] == 14 and n_runs["matlab"] != n_runs["rest"]


def test_mahony_constant_rate_gives_known_quaternion():
    """Kp = 0 in motion: the AHRS integrates the rate; constant rate -> exp map."""
    n = int(2 * FS)
    omega = np.array([0.3, -1.2, 0.7])
    gyr = np.tile(omega, (n, 1))
    acc = np.tile([0, 0, GRAVITY_M_S2], (n, 1))
    q = mahony(acc, gyr, FS, np.zeros(n, bool), init_acc_m_s2=np.array([0, 0, GRAVITY_M_S2]))
    t = np.arange(1, n + 1) / FS
    expect = Rotation.from_rotvec(omega[None, :] * t[:, None])
    got = Rotation.from_quat(quat.to_scipy(q))
    err_deg = np.rad2deg((got.inv() * expect).magnitude())
    assert err_deg.max() < 1e-3


def test_mahony_converges_to_tilt_at_rest(rng):
    q_true = quat.from_scipy(Rotation.from_euler("xyz", [20, -35, 0], degrees=True).as_quat())
    acc, gyr = _static(int(3 * FS), q=q_true, noise=0.01, rng=rng)
    stance = np.ones(acc.shape[0], bool)
    q, info = estimate_orientation(acc, gyr, FS, stance)
    up = quat.rotate(q[-1], acc.mean(axis=0))
    np.testing.assert_allclose(up / np.linalg.norm(up), [0, 0, 1], atol=2e-3)
    assert info.init_rest == (0, int(2 * FS))


def test_gyro_bias_from_initial_rest(rng):
    acc, gyr = _static(int(4 * FS), noise=0.0, rng=rng)
    bias = np.array([0.01, -0.02, 0.03])
    stance = np.zeros(acc.shape[0], bool)
    stance[: int(2 * FS)] = True
    q, info = estimate_orientation(acc, gyr + bias, FS, stance)
    np.testing.assert_allclose(info.gyr_bias_rad_s, bias, atol=1e-12)
    # after bias removal the orientation does not drift in the unaided (kp=0) part
    ang = np.rad2deg(Rotation.from_quat(quat.to_scipy(q[-1])).magnitude())
    assert ang < 1e-6


def test_vqf_at_rest_finds_gravity(rng):
    q_true = quat.from_scipy(Rotation.from_euler("xyz", [-10, 25, 40], degrees=True).as_quat())
    acc, gyr = _static(int(4 * FS), q=q_true, noise=0.01, rng=rng)
    q, _ = estimate_orientation(acc, gyr, FS, np.ones(acc.shape[0], bool), method="vqf")
    up = quat.rotate(q[-1], acc.mean(axis=0))
    np.testing.assert_allclose(up / np.linalg.norm(up), [0, 0, 1], atol=5e-3)


def _stance_pattern(n_stance, n_move, n_cycles):
    seg = np.r_[np.ones(n_stance, bool), np.zeros(n_move, bool)]
    return np.r_[np.tile(seg, n_cycles), np.ones(n_stance, bool)]


@pytest.mark.slow
def test_integration_accelerate_decelerate_gives_known_displacement():
    """+A for half of each moving period, -A for the other half: v returns to 0 exactly;
    the Euler sums give x = A dt^2 h^2 per period (h samples per half)."""
    h, A = 64, 2.0
    stance = _stance_pattern(100, 2 * h, 3)
    acc = np.zeros((stance.size, 3))
    for s, e in runs(~stance):
        acc[s : s + h, 0] = A
        acc[s + h : e, 0] = -A
    res = integrate(acc, stance, FS)
    dt = 1 / FS
    per_period = A * dt**2 * h * h
    np.testing.assert_allclose(res.position_m[-1], [3 * per_period, 0, 0], rtol=1e-12, atol=1e-15)
    assert res.open_end == stance.size
    assert np.all(res.velocity_m_s[stance] == 0)


def test_drift_removal_cancels_a_constant_bias():
    """A constant acceleration bias b in motion makes the velocity error grow linearly,
    which the drift removal takes out exactly: the displacement is as without bias."""
    h, A, b = 50, 1.5, 0.3
    stance = _stance_pattern(80, 2 * h, 2)
    acc = np.zeros((stance.size, 3))
    for s, e in runs(~stance):
        acc[s : s + h, 1] = A
        acc[s + h : e, 1] = -A
    clean = integrate(acc, stance, FS)
    biased = acc.copy()
    biased[~stance, 1] += b
    res = integrate(biased, stance, FS)
    np.testing.assert_allclose(res.velocity_m_s, clean.velocity_m_s, atol=1e-12)
    np.testing.assert_allclose(res.position_m, clean.position_m, atol=1e-12)


def test_open_final_period_is_reported_and_scale_applies():
    stance = np.r_[np.ones(50, bool), np.zeros(40, bool)]
    acc = np.zeros((stance.size, 3))
    acc[50:, 0] = 1.0
    res = integrate(acc, stance, FS, scale=2.0)
    assert res.open_end == 50
    dt = 1 / FS
    # uncorrected: v[t] = (t - 49) dt for t >= 50; x = sum v dt, doubled by the scale
    k = np.arange(1, 41)
    np.testing.assert_allclose(res.position_m[-1, 0], 2.0 * np.sum(k * dt) * dt, rtol=1e-12)


def test_earth_acceleration_removes_gravity(rng):
    q = quat.from_scipy(Rotation.random(random_state=1).as_quat())
    acc, _ = _static(10, q=q)
    np.testing.assert_allclose(earth_acceleration(np.tile(q, (10, 1)), acc), 0, atol=1e-12)


def test_jerkage_closed_form():
    t = np.arange(512) / FS
    f = 3.0
    acc = np.stack([np.sin(2 * np.pi * f * t), np.zeros_like(t), 2 * t], axis=1)
    j = jerkage(acc, FS)
    d = (np.sin(2 * np.pi * f * t[1:]) - np.sin(2 * np.pi * f * t[:-1])) * FS
    np.testing.assert_allclose(j[1:], d**2 + 4.0, rtol=1e-12)


def test_contacts_are_gated_by_stance_onsets():
    n = 2000
    stance = np.zeros(n, bool)
    onsets = [300, 700, 1100, 1500]
    for o in onsets:
        stance[o : o + 150] = True
    feat = np.zeros(n)
    true_ic = [o - 20 for o in onsets]
    for i in true_ic:
        feat[i] = 10.0
    for i in [o + 200 for o in onsets]:  # toe-off-like peaks inside the swing
        feat[i] = 12.0
    ic = initial_contacts(feat, stance, FS)
    np.testing.assert_array_equal(ic, true_ic)


def test_strides_lengths_and_flags():
    n = 1000
    x = np.linspace(0, 9.99, n)
    pos = np.stack([x, 0.5 * x, np.zeros(n)], axis=1)
    ic = np.array([100, 300, 500, 900])
    stance = np.zeros(n, bool)
    stance[100:160] = True
    inserted = np.zeros(n, bool)
    inserted[550] = True
    s = extract_strides(pos, ic, stance, FS, inserted=inserted, open_end=800)
    step = x[1] - x[0]
    np.testing.assert_allclose(s.length_horizontal_m[:2], 200 * step * np.hypot(1, 0.5))
    np.testing.assert_allclose(s.duration_s, np.diff(ic) / FS)
    np.testing.assert_allclose(s.zero_velocity_s[0], 60 / FS)
    np.testing.assert_allclose(s.moving_s[0], 140 / FS)
    assert s.flags[0] == ""
    assert "gap" in s.flags[2] and "edge" in s.flags[2] and "no_stance" in s.flags[2]
    # a stride across a stretch without stance has no length
    assert np.isnan(s.length_m[2]) and np.isnan(s.speed_m_s[2])
    assert not s.trusted[2] and s.trusted[0]


def _stride_magnitude(fs=100):
    """One stride of 1 s: stance (0.2 m/s^2) for 0.4 s, then a swing at 3 m/s^2 with a
    dip to 1.2 in its middle and a ripple to 0.6 two samples after the stance (a bump of
    0.9 between): the stance at 0.5 m/s^2 is the first 0.4 s."""
    m = np.full(fs, 3.0)
    m[: int(0.4 * fs)] = 0.2
    m[40], m[41], m[42] = 1.0, 0.9, 0.6  # growth of the stance, a ripple within 50 ms
    m[70] = 1.2  # mid-swing
    return m


def test_swing_edges_in_closed_form():
    from pipeline.stance import swing_edges

    m = _stride_magnitude()
    stance = m < 0.5
    s, e = np.array([0]), np.array([m.size])
    # the mid-swing dip: the ripple 20 ms from the stance does not count (it would be
    # the stance growing, not a segment of its own in the swing)
    assert swing_edges(m, None, None, stance, s, e, 100.0) == pytest.approx([1.2])
    # the rate gate holds the dip: no threshold puts stance there
    rate = np.zeros(m.size)
    rate[68:73] = 5.0
    assert np.isinf(swing_edges(m, rate, 1.4, stance, s, e, 100.0)).all()
    # a dip not separated from the stance by a higher sample is the stance growing
    m2 = m.copy()
    m2[40:70] = np.linspace(0.6, 1.2, 30)
    m2[70] = 1.25
    assert np.isinf(swing_edges(m2, None, None, m2 < 0.5, s, e, 100.0)).all()


def test_swing_interior_in_closed_form():
    from pipeline.strides import swing_interior

    fs = 100.0  # 5 samples: the 50 ms separation
    st = np.zeros(700, dtype=bool)
    # stride 1: its stance, a fragment after a 30 ms break, a run in its swing, a
    # fragment 20 ms before the next stance; then plain strides
    for a, b in ((100, 130), (133, 140), (180, 183), (195, 198), (200, 230)):
        st[a:b] = True
    for a in (300, 400, 500, 600):
        st[a : a + 30] = True
    ic = np.array([98, 198, 298, 398, 498, 598])
    inside = swing_interior(ic, st, fs, search_s=0.35)
    expect = np.zeros(700, dtype=bool)
    expect[145:190] = True  # after the fragment + 5, up to the fragment before - 5
    for a in (235, 335, 435, 535):
        expect[a : a + 60] = True
    np.testing.assert_array_equal(inside, expect)
    # a contact without a stance of its own (none within search_s after it) and a stride
    # with a contact missed (over 1.6 times the median) have no inside
    late = swing_interior(np.array([98, 198, 298, 398, 498, 660]), st, fs, search_s=0.35)
    assert late[435:495].all() and not late[500:].any()
    missed = swing_interior(np.array([98, 198, 298, 498, 598]), st, fs, search_s=0.35)
    assert missed[235:295].all() and not missed[300:500].any() and missed[535:595].all()


def test_a_stance_run_late_in_a_swing_does_not_stop_the_leg():
    """Paper seed 110, S01 left, T01 at 0.87 m/s^2: four stance runs of 12-109 ms inside
    four swings (the case was S01 right, T06 on the simulator before its stances varied
    from stride to stride; there two such runs had made a stride 0.26 m of a walk of
    0.82-0.99 m strides); they are no zero-velocity periods: every stride holding one
    is as long as the others."""
    from pipeline.mounts import mount_params
    from pipeline.params import LegParams
    from pipeline.process import process_leg, stance_signals
    from pipeline.sim import simulate_study

    sim = simulate_study("paper", seed=110, mount="shank", n_trials=1)
    (st,) = [s for s in sim.trials if s.trial.subject == "S01" and s.trial.trial == "T01"]
    leg = st.trial.leg("left")
    p = mount_params("shank", LegParams()).replace(stationary_threshold_m_s2=0.87)
    res = process_leg(leg.acc_m_s2, leg.gyr_rad_s, 256.0, p)
    raw = stance_signals(leg.acc_m_s2, leg.gyr_rad_s, 256.0, p)[0]
    dropped = runs(raw & res.swing)
    assert dropped.shape[0] >= 2
    held = np.unique(np.searchsorted(res.strides.i_end, dropped[:, 0]))
    # each stride against the true footprint-to-footprint stride it starts at (the
    # simulator's truth), relative to the other strides' ratio (the update's own bias)
    truth = st.truth.legs["left"]
    j = np.abs(res.strides.i_start[:, None] - truth.ic_sample[None, :-1]).argmin(axis=1)
    ratio = res.strides.length_m / truth.foot_stride_length_m[j]
    others = np.delete(ratio, held)
    for k in held:
        assert abs(ratio[k] / np.median(others) - 1.0) < 0.05, (k, ratio)


def test_the_safe_threshold_keeps_a_margin_from_the_swing_edges():
    from calib.calibrate.rounds import safe_threshold

    assert safe_threshold(np.array([np.inf, np.inf])) is None
    # fewer than three edges: the lowest
    assert safe_threshold(np.array([1.5, 1.2, np.inf]))[0] == 1.2
    # log-normal edges (log SD 0.1 about log 1.5): the 1 % bound of the prediction
    # interval of a sixth stride (Student's t with 4 degrees of freedom: 3.747), under the
    # lowest
    e = np.exp(np.log(1.5) + 0.1 * np.array([-1.0, -0.5, 0.0, 0.5, 1.0]))
    q = np.exp(np.log(1.5) - 3.747 * np.sqrt(1.2) * np.std(np.log(e), ddof=1))
    limit, how = safe_threshold(e)
    assert limit == pytest.approx(q, rel=1e-4) and limit < e.min() and "1% bound" in how
    # edges all alike: the lowest
    assert safe_threshold(np.full(4, 1.3))[0] == pytest.approx(1.3)


def _contacts_reference(feature, stance, fs, min_interval_s, rel_height, search_s):
    """:func:`initial_contacts` as the module doc states it, one onset at a time in plain
    Python (the compiled windows and merge must give the same samples)."""
    n = feature.shape[0]
    moving = ~stance
    level = np.percentile(feature[moving], 99) if moving.any() else np.max(feature, initial=0.0)
    peaks, _ = signal.find_peaks(feature, height=rel_height * level)
    onsets = [int(s) for s, _ in runs(stance) if s > 0]
    out = []
    for onset in onsets:
        cand = [
            p
            for p in peaks
            if onset - round(search_s * fs) <= p <= min(n, onset + round(0.05 * fs))
        ]
        if cand:
            out.append(max(cand, key=lambda p: (feature[p], -p)))  # the first highest
    keep = []
    for i in sorted(set(out)):
        if keep and i - keep[-1] < round(min_interval_s * fs):
            if feature[i] > feature[keep[-1]]:
                keep[-1] = i
        else:
            keep.append(i)
    return np.asarray(keep, dtype=np.int64)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    stance_share=st.floats(0.05, 0.9),
    ties=st.booleans(),
    min_interval_s=st.floats(0.0, 1.0),
    rel_height=st.floats(0.0, 0.5),
    search_s=st.floats(0.0, 0.3),
)
def test_initial_contacts_match_the_plain_statement(
    seed, stance_share, ties, min_interval_s, rel_height, search_s
):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(20, 2000))
    feature = rng.gamma(1.0, size=n) ** 3
    if ties:
        feature = np.round(feature, 1)
    stance = rng.random(n) < stance_share
    kw = dict(min_interval_s=min_interval_s, rel_height=rel_height, search_s=search_s)
    got = initial_contacts(feature, stance, 100.0, **kw)
    assert got.dtype == np.int64
    assert np.array_equal(got, _contacts_reference(feature, stance, 100.0, **kw))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(0, 300))
def test_row_norms_are_numpys(seed, n):
    from pipeline.stance import row_norms, row_sumsq

    x = np.random.default_rng(seed).normal(size=(n, 3)) * 10.0
    assert np.allclose(row_sumsq(x), np.einsum("ij,ij->i", x, x), rtol=4e-16, atol=0)
    assert np.allclose(row_norms(x), np.linalg.norm(x, axis=1), rtol=4e-16, atol=0)
    assert np.array_equal(row_sumsq(x[::2]), row_sumsq(x)[::2])  # a strided view as well


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 400),
    cutoff=st.floats(0.001, 40.0),
    kind=st.sampled_from(["low", "high"]),
)
def test_the_compiled_rest_mode_filter_is_the_two_lfilter_passes(seed, n, cutoff, kind):
    """filtfilt's rest mode runs first-order filters in one compiled loop; it must give the
    very floats of the two scipy.signal.lfilter passes it replaced (the plain statement)."""
    from pipeline.stance import PADLEN, filtfilt

    rng = np.random.default_rng(seed)
    x = rng.normal(size=n) * 3.0 + 9.8
    level = float(rng.normal() + 9.8)
    b, a = butter1(cutoff, 256.0, kind)
    pad = np.full(PADLEN["rest"], level)
    ext = np.concatenate([pad, x, pad])
    zi = signal.lfilter_zi(b, a)
    y = signal.lfilter(b, a, ext, zi=zi * ext[0])[0]
    y = signal.lfilter(b, a, y[::-1], zi=zi * y[-1])[0][::-1]
    want = y[PADLEN["rest"] : -PADLEN["rest"]]
    assert np.array_equal(filtfilt(b, a, x, "rest", level), want)


def test_a_higher_order_filter_in_rest_mode_takes_scipys_path():
    from pipeline.stance import PADLEN, filtfilt

    x = np.sin(np.linspace(0, 20, 500)) + 1.0
    b, a = signal.butter(2, 0.1)
    pad = np.full(PADLEN["rest"], 1.0)
    ext = np.concatenate([pad, x, pad])
    zi = signal.lfilter_zi(b, a)
    y = signal.lfilter(b, a, ext, zi=zi * ext[0])[0]
    y = signal.lfilter(b, a, y[::-1], zi=zi * y[-1])[0][::-1]
    assert np.array_equal(filtfilt(b, a, x, "rest", 1.0), y[PADLEN["rest"] : -PADLEN["rest"]])
