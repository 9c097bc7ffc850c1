"""Where the foot reads short on pyshoe-vicon (experiments/foot_stance_motion.py).

The trimming probe on a closed-form mask; on ``../shared/data/pyshoe-vicon`` (skipped when
absent), two walks: the reference's definition is not the cause (the Vicon at the
runtime's own stride points agrees with it within 0.3 %), and the foot does travel forward
while the runtime holds it at zero velocity (measured 3.5 and 6.0 mm per stride on these
two walks, 6.6 mm over all ten).
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import SHARED_DATA, experiment, shared_file

E = experiment("foot_stance_motion")


def test_trim_runs_shortens_interior_runs_and_keeps_the_rests():
    st = np.zeros(40, dtype=bool)
    st[0:5] = True  # opening rest: kept whole
    st[10:20] = True  # 10 samples: trimmed by 2 at each end
    st[25:29] = True  # 4 samples: too short, keeps its middle 3
    st[35:40] = True  # closing rest: kept whole
    out = E.trim_runs(st, trim=2, keep=3)
    expect = np.zeros(40, dtype=bool)
    expect[0:5] = expect[12:18] = expect[25:28] = expect[35:40] = True
    np.testing.assert_array_equal(out, expect)
    np.testing.assert_array_equal(E.trim_runs(st, trim=0, keep=3), st)


def test_trimmed_zupt_restores_the_runtime():
    from pipeline import process

    original = process.integrate
    with E.trimmed_zupt(0.02):
        assert process.integrate is not original
    assert process.integrate is original


@pytest.fixture(scope="module")
def travel():
    shared_file("pyshoe-vicon/manifest.csv")
    return E.part1(SHARED_DATA, walks=2)


def test_the_reference_definition_is_not_why_the_foot_reads_short(travel):
    assert len(travel) >= 30
    pct = 100 * (travel.vicon_m / travel.ref_m - 1)
    assert abs(np.median(pct)) < 0.3


def test_the_foot_travels_forward_while_held_at_zero_velocity(travel):
    mm = 1e3 * travel.in_stance_m
    for _, walk in travel.assign(mm=mm).groupby("walk"):
        assert 1.0 < walk.mm.median() < 20.0


def test_sensor_point_lengths_recover_a_known_offset():
    """Strides built from a known offset and heading: the moved reference equals the IMU's
    own length exactly; with no offset it is the FOOT point's length."""
    rng = np.random.default_rng(0)
    r = np.array([0.02, -0.01, 0.03])
    k = 12
    d_foot = rng.normal(size=(k, 2))
    d_rot = rng.normal(scale=0.5, size=(k, 2, 3))
    psi = rng.uniform(-np.pi, np.pi, size=k)
    d_imu = np.array([E._rz(p) @ df + dr @ r for p, df, dr in zip(psi, d_foot, d_rot, strict=True)])
    got = E.sensor_point_lengths(d_imu, d_foot, d_rot, r, iterations=50)
    np.testing.assert_allclose(got, np.linalg.norm(d_imu, axis=1), rtol=1e-9)
    bare = E.sensor_point_lengths(d_imu, d_foot, d_rot, np.zeros(3))
    np.testing.assert_allclose(bare, np.linalg.norm(d_foot, axis=1), rtol=1e-12)


@pytest.fixture(scope="module")
def offsets():
    shared_file("pyshoe-vicon/manifest.csv")
    return E.part3(SHARED_DATA, walks=2)


def test_the_sensor_sits_centimetres_from_the_vicon_point(offsets):
    """Measured on the first two walks: 34 and 39 mm, the fit lowering the specific
    force's residual (3.75 -> 3.22 and 7.32 -> 6.88 m/s^2)."""
    assert len(offsets) == 2
    assert (offsets.r_mm > 15).all() and (offsets.r_mm < 60).all()
    assert (offsets.rms_m_s2 < offsets.rms0_m_s2).all()
    r = offsets[["r_x_mm", "r_y_mm", "r_z_mm"]].to_numpy()
    assert np.linalg.norm(r[0] - r[1]) < 20  # the same mount, walk to walk


def test_the_sensor_point_explains_spread_not_the_short_reading(offsets):
    """Against the sensor's own point each walk's strides spread less (measured SD 1.11 ->
    1.02 % and 1.38 -> 1.15 %) and the two walks still read short (-1.17 -> -0.91 %)."""
    for foot, sensor in zip(offsets["_foot_pct"], offsets["_sensor_pct"], strict=True):
        assert sensor.std(ddof=1) < foot.std(ddof=1)
    assert np.concatenate(offsets["_sensor_pct"].to_list()).mean() < -0.3
