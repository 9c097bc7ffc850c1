"""The shank's pivot radius from the recording itself (issue 15)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from pipeline.constants import GRAVITY_M_S2
from pipeline.mounts import describe_params, mount_params
from pipeline.params import LegParams
from pipeline.process import estimate_pivot_vector, quantile_linear
from pipeline.quaternion import conjugate, rotate


def _pivoting_body(r_body, fs=100.0, amp=0.4, f=1.0, periods=3, amp_y=None):
    """A rigid body turning about a fixed point (the origin), first about its x axis,
    then about its y axis (``theta = amp (1 - cos 2 pi f t)``, ``amp_y`` about y if
    given: at rest at the switch), with the sensor at ``r_body``. Returns ``q, a_earth
    (gravity removed), gyr``; :func:`_specific_force` gives what the sensor reads."""
    t = np.arange(int(periods * fs / f)) / fs
    qs, ws, als = [], [], []
    for axis, a in ((np.array([1.0, 0, 0]), amp), (np.array([0, 1.0, 0]), amp_y or amp)):
        th = a * (1 - np.cos(2 * np.pi * f * t))
        dth = a * 2 * np.pi * f * np.sin(2 * np.pi * f * t)
        ddth = a * (2 * np.pi * f) ** 2 * np.cos(2 * np.pi * f * t)
        qs.append(np.column_stack([np.cos(th / 2), np.outer(np.sin(th / 2), axis)]))
        ws.append(np.outer(dth, axis))
        als.append(np.outer(ddth, axis))
    q, w, al = np.vstack(qs), np.vstack(ws), np.vstack(als)
    a_body = np.cross(al, r_body) + np.cross(w, np.cross(w, r_body))
    return q, rotate(q, a_body), w


def _specific_force(q, a_e):
    return rotate(conjugate(q), a_e + [0.0, 0.0, GRAVITY_M_S2])


@pytest.mark.parametrize("r", [[0.0, 0.0, 0.28], [0.02, -0.03, 0.10], [0.05, 0.04, 0.45]])
def test_estimate_recovers_a_known_pivot_vector(r):
    r = np.asarray(r)
    q, a_e, gyr = _pivoting_body(r)
    stance = np.ones(q.shape[0], dtype=bool)
    est, used = estimate_pivot_vector(_specific_force(q, a_e), gyr, stance, 100.0)
    assert used > 100
    # within 1 % of |r| (the Savitzky-Golay derivative's bias at 1 Hz, 0.4 rad)
    assert np.linalg.norm(est - r) < 0.01 * np.linalg.norm(r)


def test_a_radius_no_shank_has_loses_its_least_excited_direction_not_the_estimate():
    """Turning mostly about x (about y at a quarter of the amplitude), the x component of ``r``
    is the least excited; with 0.6 m there the full solution (0.63 m) is longer than
    any shank (PIVOT_RADIUS_RANGE_M): the estimate drops that direction and keeps the
    well-excited ones (the simulated paretic shank once lost its whole estimate this way
    and read +5 % on a trial)."""
    from pipeline.process import PIVOT_RADIUS_RANGE_M

    r = np.array([0.6, 0.0, 0.2])
    q, a_e, gyr = _pivoting_body(r, amp_y=0.4 / 4)
    stance = np.ones(q.shape[0], dtype=bool)
    est, _ = estimate_pivot_vector(_specific_force(q, a_e), gyr, stance, 100.0)
    lo, hi = PIVOT_RADIUS_RANGE_M
    assert lo <= np.linalg.norm(est) <= hi
    np.testing.assert_allclose(est, [0.0, 0.0, 0.2], atol=0.01)
    # in range, the same turning recovers the whole vector, x included
    r_in = np.array([0.3, 0.0, 0.2])
    q, a_e, gyr = _pivoting_body(r_in, amp_y=0.4 / 4)
    est, _ = estimate_pivot_vector(_specific_force(q, a_e), gyr, stance, 100.0)
    assert np.linalg.norm(est - r_in) < 0.01 * np.linalg.norm(r_in)


def test_gravity_comes_from_each_stance_run_not_from_an_orientation():
    """The estimate needs no attitude: each stance run's gravity is its own unknown,
    carried through the run by the rate. Three runs, each standing in its own tilt
    (0, 0.3 and -0.2 rad about x) and turning by its own amplitude, give ``r``; with the
    run frames left out (the rate not used to carry gravity) the same data give
    (-0.006, 0.068, 0.463) m."""
    from pipeline.quaternion import multiply

    r = np.array([0.01, 0.02, 0.25])
    acc, gyr, stance = [], [], []
    for tilt, amp in ((0.0, 0.4), (0.3, 0.2), (-0.2, 0.6)):
        q, a_e, w = _pivoting_body(r, periods=2, amp=amp)
        n = q.shape[0]
        qt = np.tile([np.cos(tilt / 2), np.sin(tilt / 2), 0.0, 0.0], (n, 1))
        acc.append(_specific_force(multiply(qt, q), rotate(qt, a_e)))
        gyr.append(w)
        stance.append(np.arange(n) < n - 10)
    est, _ = estimate_pivot_vector(np.vstack(acc), np.vstack(gyr), np.concatenate(stance), 100.0)
    assert np.linalg.norm(est - r) < 0.01 * np.linalg.norm(r)


def test_the_simulated_shank_radius_does_not_come_out_short():
    """Paper preset, seed 101, noise and device errors off: the estimate of every leg
    within 3 % of the sensor's true distance from the ankle (the simulator's own
    rockers and impacts leave +2.0 to +2.9 %). With gravity from the AHRS it came out
    1-2 cm short, by 2-8 % and by different amounts on different wearers (0.293-0.303 m
    for 0.31 m, 0.221-0.223 m for 0.24 m), which is a per-wearer stride bias of -1.6 to
    +0.3 %."""
    from pipeline.process import process_leg
    from pipeline.sim import simulate_study

    sim = simulate_study(
        "paper", seed=101, mount="shank", n_trials=1, device_errors=False, noise=False
    )
    for st_ in sim.trials:
        for side in ("left", "right"):
            leg = st_.trial.leg(side)
            true = np.linalg.norm(st_.truth.legs[side].model.sensor_offset_m)
            res = process_leg(leg.acc_m_s2, leg.gyr_rad_s, 256.0, mount_params("shank"))
            est = np.linalg.norm(res.pivot_r_m[0])
            assert abs(est / true - 1) < 0.03, (st_.truth.subject, side, est, true)


@pytest.mark.xfail(
    strict=True,
    reason="issue 16/18, open: with the shank's stance rate measured on the real walker "
    "(steady over the flat foot, pipeline.sim.gait.STANCE_FLAT_RATE) the healthy H01 reads "
    "+1.32/+1.06 % and the slower S01 +0.36/+0.41 % (18-26 strides per leg): the pivot "
    "update's bias grows with walking speed, a bias of the wearer's own; it is the radius "
    "estimate's (H01's 0.314 m read as 0.323-0.327 m; with the true distances fixed "
    "+0.54/+0.52 and +0.31/+0.40 %)",
)
def test_the_estimated_radius_leaves_no_wearer_its_own_stride_bias():
    """Paper preset, seed 101, six trials, device errors off, the shank defaults: the four
    legs' mean stride errors within 0.75 % of each other and 1 % of 0 (measured on the
    simulator before its stance profile was measured on the real walker: +0.34 to +0.58 %;
    now +0.36 to +1.32 %). A device's scale is shared by the wearers who wear it, so a
    bias of the wearer's own is what calibration cannot take out: with gravity from the
    AHRS the legs read -1.90 to +0.25 % (S01 left against S01 right: 2.2 %)."""
    from pipeline.agreement import evaluate_study
    from pipeline.mounts import MountSettings
    from pipeline.sim import simulate_study

    sim = simulate_study("paper", seed=101, mount="shank", n_trials=6, device_errors=False)
    s = evaluate_study(sim.study, base=MountSettings(zupt="pivot")).strides
    s = s[s["included"].astype(bool)]
    eps = 100 * (s["length_m"] - s["ref_length_m"]) / s["ref_length_m"]
    means = eps.groupby([s["subject"], s["side"]]).mean()
    assert len(means) == 4
    assert means.max() - means.min() < 0.75, means
    assert means.abs().max() < 1.0, means


def test_too_few_turning_samples_gives_none():
    est, used = estimate_pivot_vector(
        np.zeros((200, 3)), np.zeros((200, 3)), np.ones(200, bool), 100.0
    )
    assert est is None and used == 0


def test_shank_default_is_estimated_and_numbers_stay():
    assert mount_params("shank").pivot_radius_m is None
    assert "estimated" in describe_params(mount_params("shank"))
    assert LegParams().pivot_radius_m == 0.28
    assert mount_params("shank", defaults="seed").pivot_radius_m == 0.28


def test_twin_takes_the_runtimes_estimated_vector():
    """With the radius estimated, the twin is built with the runtime's own vector and
    equals the runtime in the hard limit (as tests/test_parity.py at a fixed radius)."""
    pytest.importorskip("jax")
    from calib._jax import jnp
    from calib.layout import build_leg
    from calib.process import LegValues, settings_from
    from calib.process import process_leg as twin_process_leg
    from pipeline.process import process_leg
    from pipeline.sim import simulate_study

    rec = simulate_study("paper", seed=0, mount="shank", n_trials=1).study.trials[0].leg("left")
    p = LegParams(zupt="pivot", pivot_radius_m=None)
    res = process_leg(rec.acc_m_s2, rec.gyr_rad_s, 256.0, p)
    assert len(res.pivot_r_m) == 1 and 0.03 < np.linalg.norm(res.pivot_r_m[0]) < 0.5
    data = build_leg(rec.acc_m_s2, rec.gyr_rad_s, 256.0, p, result=res)
    np.testing.assert_array_equal(data.pivot_r_m, res.pivot_r_m[0])
    v = LegValues(jnp.asarray(p.stationary_threshold_m_s2), jnp.asarray(256.0), jnp.asarray(1.0))
    leg = twin_process_leg(data, v, 1e-9, settings_from(p))
    n = rec.acc_m_s2.shape[0]
    assert np.abs(np.asarray(leg.position_m)[:n] - res.position_m).max() < 1e-8


@settings(max_examples=400, deadline=None)
@given(
    x=hnp.arrays(
        np.float64,
        st.integers(1, 300),
        elements=st.one_of(
            st.floats(-1e6, 1e6, allow_nan=False),
            st.sampled_from([0.0, 1.0, 2.5]),  # ties
        ),
    ),
    q=st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.0, 0.1, 0.5, 0.8, 1.0])),
)
def test_quantile_linear_is_numpys_quantile(x, q):
    """The trimmed fit's one-partition quantile gives numpy's float exactly."""
    assert quantile_linear(x, q) == np.quantile(x, q)


def test_quantile_linear_nan_as_numpy():
    x = np.array([1.0, np.nan, 3.0, 0.5])
    assert np.isnan(quantile_linear(x, 0.8)) and np.isnan(np.quantile(x, 0.8))


def _skew(v):
    """``(n, 3, 3)`` matrices ``[v]x``."""
    z = np.zeros(v.shape[0])
    x, y, w = v[:, 0], v[:, 1], v[:, 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], 1
    )


def test_compiled_pivot_kernels_are_the_numpy_expressions():
    """:mod:`pipeline.pivot` against the numpy it replaced: the Savitzky-Golay filter at
    chosen rows, the design in each run's frame, the centred normal equations over the
    kept samples (a run with none kept included) and the residuals."""
    from scipy.ndimage import convolve1d

    from pipeline.pivot import filtered_at, pivot_design, pivot_normal, pivot_residuals

    rng = np.random.default_rng(3)
    n = 400
    x = rng.normal(size=(n, 3))
    kernel = rng.normal(size=7)
    at = np.sort(rng.choice(n, 60, replace=False))
    at[0], at[-1] = 0, n - 1  # both ends, where "nearest" holds the edge sample
    want = convolve1d(x, kernel, axis=0, mode="nearest")[at]
    assert np.allclose(filtered_at(x, kernel, at), want, rtol=0, atol=1e-13)

    m = 90
    w, alpha, acc = (rng.normal(size=(m, 3)) for _ in range(3))
    q = rng.normal(size=(m, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    a, f = pivot_design(w, alpha, q, acc)
    c = _skew(alpha) + _skew(w) @ _skew(w)
    a_want = np.stack([rotate(q, c[:, :, j]) for j in range(3)], axis=2)
    assert np.allclose(a, a_want, atol=1e-13) and np.allclose(f, rotate(q, acc), atol=1e-13)

    seg = np.repeat(np.arange(4), [30, 25, 20, 15])
    keep = (rng.random(m) < 0.7).astype(float)
    keep[seg == 2] = 0.0  # a run with nothing kept: its mean is 0
    ata, atb, ma, mf = pivot_normal(a, f, seg, 4, keep)
    first = np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]])
    cnt = np.maximum(np.add.reduceat(keep, first), 1.0)
    fc = f - (np.add.reduceat(keep[:, None] * f, first) / cnt[:, None])[seg]
    ac = a - (np.add.reduceat(keep[:, None, None] * a, first) / cnt[:, None, None])[seg]
    ak = ac[keep > 0].reshape(-1, 3)
    assert np.allclose(ata, ak.T @ ak, atol=1e-11)
    assert np.allclose(atb, ak.T @ fc[keep > 0].reshape(-1), atol=1e-11)
    r = rng.normal(size=3)
    res = pivot_residuals(a, f, seg, ma, mf, r)
    assert np.allclose(res, np.sum((ac @ r - fc) ** 2, axis=1), atol=1e-11)
