"""The JAX twin against the runtime: parity in the hard limit, gradients against finite
differences, edge cases, and no recompilation for new parameter values.

One table of cases drives the parity tests. Every case is padded to one buffer and one
number of contact slots, so the whole table shares one compiled function.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_file

from pipeline.constants import GRAVITY_M_S2
from pipeline.io import read_imu
from pipeline.params import LegParams
from pipeline.process import process_leg
from pipeline.types import LegRecording

jax = pytest.importorskip("jax")
from calib._jax import jnp  # noqa: E402
from calib.batch import LegKey, batch_jacobian, batch_outputs, build_batch  # noqa: E402

HARD_T = 1e-6  # m/s^2: sigmoid weights are 0 or 1 to double precision but within 1e-5
BUFFER = 17408  # samples: the longest real case (NGIMU loop, 16578) rounded up
CONTACTS = 48


def _crop(rec: LegRecording, t0: float, t1: float, fs: float) -> LegRecording:
    s = slice(int(t0 * fs), int(t1 * fs))
    return LegRecording(rec.acc_m_s2[s], rec.gyr_rad_s[s], fs, rec.side)


def _real_cases():
    """(name, recording, rate) of the real recordings in ../shared/data."""
    cases = []
    p = shared_file("ximu-gait-tracking/straightLine_CalInertialAndMag.csv")
    cases.append(
        ("ximu straight 6-26 s", _crop(read_imu(p, fs_nominal_hz=256), 6, 26, 256.0), 256.0)
    )
    p = shared_file("ximu-gait-tracking/stairsAndCorridor_CalInertialAndMag.csv")
    cases.append(("ximu stairs 5-53 s", _crop(read_imu(p, fs_nominal_hz=256), 5, 53, 256.0), 256.0))
    p = shared_file("xio-gait-tracking/short_walk.csv")
    cases.append(("ngimu loop", read_imu(p), 398.313))
    p = shared_file("gaitmap-healthy/imu_sample_ic_stride.csv")
    for side in ("left", "right"):
        cases.append((f"gaitmap healthy {side}", read_imu(p, side=side), 102.4))
    p = shared_file("gaitmap-ms/imu_sample_ms_left.csv")
    cases.append(("gaitmap ms left", read_imu(p), 102.4))
    return cases


@pytest.fixture(scope="module")
def real_batch():
    cases = _real_cases()
    params = LegParams()
    legs = [(LegKey(name, "1", rec.side, ""), rec, fs, params) for name, rec, fs in cases]
    batch = build_batch(legs, n_buffer=BUFFER, n_contacts=CONTACTS)
    return cases, params, batch


def _x_index(n_legs, thr, fs, scale):
    x = np.concatenate([[thr], fs, [scale]])
    index = np.stack(
        [np.zeros(n_legs, int), 1 + np.arange(n_legs), np.full(n_legs, n_legs + 1)], axis=1
    )
    return jnp.asarray(x), jnp.asarray(index)


def test_parity_on_real_recordings(real_batch):
    cases, params, batch = real_batch
    fs = np.array([c[2] for c in cases])
    x, index = _x_index(len(cases), params.stationary_threshold_m_s2, fs, 1.0)
    out = batch_outputs(batch.data, x, index, HARD_T, batch.settings)
    for i, (name, rec, rate) in enumerate(cases):
        ref = process_leg(rec.acc_m_s2, rec.gyr_rad_s, rate, params)
        k = ref.strides.n
        assert k >= 5, name
        d = np.abs(np.asarray(out.length_m[i, :k]) - ref.strides.length_m)
        assert np.median(d) < 1e-3 and d.max() < 5e-3, (name, d.max())
        dh = np.abs(np.asarray(out.length_horizontal_m[i, :k]) - ref.strides.length_horizontal_m)
        assert dh.max() < 5e-3, name
        end = np.linalg.norm(np.asarray(out.final_position_m[i]) - ref.position_m[-1])
        assert end < 5e-3, (name, end)
        np.testing.assert_allclose(np.asarray(out.duration_s[i, :k]), ref.strides.duration_s)


SIM_BUFFER = 6144


@pytest.fixture(scope="module")
def sim_batch():
    """Simulated cases: the paper preset's two subjects, shank (pivot-aware update) and
    foot (plain update), device errors and noise on."""
    from pipeline.sim import simulate_study

    cases = []
    for mount, zupt in (("shank", "pivot"), ("foot", "plain")):
        sim = simulate_study("paper", seed=0, mount=mount, n_trials=1)
        for t in sim.study.trials:
            for side in ("left", "right"):
                cases.append(
                    (f"sim {mount} {t.subject} {side}", t.leg(side), 256.0, LegParams(zupt=zupt))
                )
    return cases


@pytest.mark.slow
@pytest.mark.parametrize("zupt", ["pivot", "plain"])
def test_parity_on_simulated_studies(sim_batch, zupt):
    cases = [c for c in sim_batch if c[3].zupt == zupt]
    legs = [(LegKey(name, "1", rec.side, ""), rec, fs, p) for name, rec, fs, p in cases]
    batch = build_batch(legs, n_buffer=SIM_BUFFER, n_contacts=16)
    fs = np.array([c[2] for c in cases])
    x, index = _x_index(len(cases), cases[0][3].stationary_threshold_m_s2, fs, 1.0)
    out = batch_outputs(batch.data, x, index, HARD_T, batch.settings)
    for i, (name, rec, rate, params) in enumerate(cases):
        ref = process_leg(rec.acc_m_s2, rec.gyr_rad_s, rate, params)
        k = ref.strides.n
        assert k >= 4, name
        d = np.abs(np.asarray(out.length_m[i, :k]) - ref.strides.length_m)
        assert np.median(d) < 1e-3 and d.max() < 5e-3, (name, d.max())
        end = np.linalg.norm(np.asarray(out.final_position_m[i]) - ref.position_m[-1])
        assert end < 5e-3, (name, end)


def test_parity_at_other_parameter_values(real_batch):
    """The structure was fixed at the defaults; the hard limit still follows the runtime
    when the threshold, rate and scale change (as long as the contacts stay the same)."""
    cases, params, batch = real_batch
    name, rec, rate = cases[0]
    new = params.replace(stationary_threshold_m_s2=0.55, scale=0.97)
    fs_new = rate * 1.003
    fs = np.array([c[2] for c in cases])
    fs[0] = fs_new
    x, index = _x_index(len(cases), 0.55, fs, 0.97)
    out = batch_outputs(batch.data, x, index, HARD_T, batch.settings)
    ref = process_leg(rec.acc_m_s2, rec.gyr_rad_s, fs_new, new)
    k = ref.strides.n
    assert np.array_equal(ref.contacts, np.asarray(batch.data.contacts[0, : k + 1]))
    d = np.abs(np.asarray(out.length_m[0, :k]) - ref.strides.length_m)
    assert d.max() < 5e-3 and np.median(d) < 1e-3


def test_no_recompile_for_new_values(real_batch):
    cases, params, batch = real_batch
    fs = np.array([c[2] for c in cases])
    x, index = _x_index(len(cases), params.stationary_threshold_m_s2, fs, 1.0)
    batch_outputs(batch.data, x, index, HARD_T, batch.settings)
    before = batch_outputs._cache_size()
    x2, _ = _x_index(len(cases), 0.6, fs * 1.01, 1.05)
    batch_outputs(batch.data, x2, index, 0.05, batch.settings)
    assert batch_outputs._cache_size() == before


# ---- gradients: a small synthetic case, one compiled Jacobian for every check ----

FS = 256.0


def _walk(n_strides=4, rest_s=1.5, still=True, seed=0, stance_rate=0.0):
    rng = np.random.default_rng(seed)
    rest = int(rest_s * FS)
    st, sw = int(0.4 * FS), int(0.6 * FS)
    t = np.arange(sw) / FS
    acc = [np.tile([0, 0, GRAVITY_M_S2], (rest, 1))]
    gyr = [np.zeros((rest, 3))]
    for _ in range(n_strides):
        a = np.tile([0.0, 0, GRAVITY_M_S2], (sw, 1))
        a[:, 0] += 6.0 * np.sin(2 * np.pi * t / (sw / FS))
        a[:, 2] += 2.0 * np.sin(np.pi * t / (sw / FS))
        a[-3:, 2] += 25.0
        g = np.zeros((sw, 3))
        g[:, 1] = 2.0 * np.sin(2 * np.pi * t / (sw / FS))
        acc += [a, np.tile([0, 0, GRAVITY_M_S2], (st, 1))]
        g_st = np.zeros((st, 3))  # the shank rolling over the ankle in stance
        g_st[:, 1] = stance_rate * np.sin(np.pi * np.arange(st) / st)
        gyr += [g, g_st]
    acc.append(np.tile([0, 0, GRAVITY_M_S2], (rest, 1)))
    gyr.append(np.zeros((rest, 3)))
    acc, gyr = np.vstack(acc), np.vstack(gyr)
    noise = 0.15 if still else 0.0
    return LegRecording(
        acc + rng.normal(0, noise, acc.shape), gyr + rng.normal(0, 0.01, gyr.shape), FS, "left"
    )


SMALL_BUFFER = 2048


@pytest.fixture(scope="module")
def small_batch():
    params = LegParams()
    legs = [
        (LegKey("walk", "1", "left", ""), _walk(), FS, params),
        (LegKey("walk", "2", "left", ""), _walk(n_strides=3, seed=1), FS, params),
    ]
    return build_batch(legs, n_buffer=SMALL_BUFFER, n_contacts=8)


def _small_x(thr=0.49, fs=FS, scale=1.0):
    return (jnp.asarray([thr, fs, scale]), jnp.asarray(np.tile(np.arange(3), (2, 1))))


def _flat(out):
    return np.concatenate(
        [
            np.asarray(out.length_m).ravel(),
            np.asarray(out.final_position_m).ravel(),
            np.asarray(out.start_to_end_horizontal_m).ravel(),
        ]
    )


@pytest.mark.slow
@pytest.mark.parametrize("temperature", [0.2, 0.05, 0.02])
def test_gradients_match_finite_differences(small_batch, temperature):
    b = small_batch
    x, index = _small_x()
    value, jac = batch_jacobian(b.data, x, index, temperature, b.settings)
    J = np.concatenate(
        [
            np.asarray(jac.length_m).reshape(-1, 3),
            np.asarray(jac.final_position_m).reshape(-1, 3),
            np.asarray(jac.start_to_end_horizontal_m).reshape(-1, 3),
        ]
    )
    for k, h in enumerate((1e-5, 1e-3, 1e-6)):
        e = np.zeros(3)
        e[k] = h
        up = _flat(batch_outputs(b.data, x + e, index, temperature, b.settings))
        dn = _flat(batch_outputs(b.data, x - e, index, temperature, b.settings))
        fd = (up - dn) / (2 * h)
        scale = np.abs(fd).max()
        assert scale > 0
        assert np.abs(J[:, k] - fd).max() < 1e-4 * scale, (k, temperature)


@pytest.mark.slow
def test_pivot_radius_column_matches_finite_differences():
    """With the pivot-aware update and a fourth value per leg (the radius), the Jacobian's
    four columns against central differences; the radius column is nonzero, and equal
    for any step (the outputs are affine in the radius where the norm is)."""
    params = LegParams(zupt="pivot")
    legs = [
        (LegKey("walk", "1", "left", ""), _walk(stance_rate=1.5), FS, params),
        (LegKey("walk", "2", "left", ""), _walk(n_strides=3, seed=1, stance_rate=1.5), FS, params),
    ]
    b = build_batch(legs, n_buffer=SMALL_BUFFER, n_contacts=8)
    x = jnp.asarray([0.49, FS, 1.02, 0.31])
    index = jnp.asarray(np.tile(np.arange(4), (2, 1)))
    value, jac = batch_jacobian(b.data, x, index, 0.05, b.settings)
    J = np.concatenate(
        [
            np.asarray(jac.length_m).reshape(-1, 4),
            np.asarray(jac.final_position_m).reshape(-1, 4),
            np.asarray(jac.start_to_end_horizontal_m).reshape(-1, 4),
        ]
    )
    assert (
        np.abs(_flat(value) - _flat(batch_outputs(b.data, x, index, 0.05, b.settings))).max()
        < 1e-12
    )
    for k, h in enumerate((1e-5, 1e-3, 1e-6, 1e-4)):
        e = np.zeros(4)
        e[k] = h
        up = _flat(batch_outputs(b.data, x + e, index, 0.05, b.settings))
        dn = _flat(batch_outputs(b.data, x - e, index, 0.05, b.settings))
        fd = (up - dn) / (2 * h)
        scale = np.abs(fd).max()
        assert scale > 0, k
        assert np.abs(J[:, k] - fd).max() < 1e-4 * scale, k
    # the radius enters: 1 cm moves the stride lengths by millimetres
    assert np.abs(np.asarray(jac.length_m)[..., 3]).max() * 0.01 > 1e-3
    # radius given as the built one: the same outputs as the three-value form
    x3 = jnp.asarray([0.49, FS, 1.02])
    same = batch_outputs(b.data, x.at[3].set(params.pivot_radius_m), index, 0.05, b.settings)
    three = batch_outputs(b.data, x3, index[:, :3], 0.05, b.settings)
    assert np.abs(_flat(same) - _flat(three)).max() < 1e-12


@pytest.mark.slow
def test_threshold_gradient_is_nonzero_at_operating_temperature(small_batch):
    b = small_batch
    x, index = _small_x()
    _, jac = batch_jacobian(b.data, x, index, 0.05, b.settings)
    g = np.asarray(jac.length_m)[..., 0][np.asarray(b.data.stride_mask)]
    assert np.abs(g).max() > 1e-3  # metres of stride per m/s^2 of threshold


@pytest.mark.slow
@pytest.mark.parametrize("case", ["no stance", "all stance", "large threshold"])
def test_edge_cases_are_finite(small_batch, case):
    b = small_batch
    thr = {"no stance": 1e-4, "all stance": 50.0, "large threshold": 5.0}[case]
    x, index = _small_x(thr=thr)
    value, jac = batch_jacobian(b.data, x, index, 0.05, b.settings)
    for leaf in jax.tree_util.tree_leaves((value, jac)):
        assert np.isfinite(np.asarray(leaf, dtype=float)).all(), case


@pytest.mark.slow
def test_single_stride_and_padded_slots_are_finite():
    params = LegParams()
    one = _walk(n_strides=2, seed=3)
    legs = [(LegKey("one", "1", "left", ""), one, FS, params)]
    b = build_batch(legs, n_buffer=SMALL_BUFFER, n_contacts=8, n_slots=2)
    x, index = _small_x()
    value, jac = batch_jacobian(b.data, x, index, 0.05, b.settings)
    assert int(np.asarray(b.data.stride_mask[0]).sum()) == 1
    for leaf in jax.tree_util.tree_leaves((value, jac)):
        assert np.isfinite(np.asarray(leaf, dtype=float)).all()
    ref = process_leg(one.acc_m_s2, one.gyr_rad_s, FS, params)
    hard = batch_outputs(
        b.data, x.at[0].set(params.stationary_threshold_m_s2), index, HARD_T, b.settings
    )
    assert abs(float(hard.length_m[0, 0]) - ref.strides.length_m[0]) < 1e-6


@pytest.mark.slow
def test_strapdown_equals_the_stages_one_after_another(small_batch):
    """The fused scan (AHRS, gravity removal, velocity recurrence) against the stage
    functions run in turn, with their derivatives; and the AHRS start against the
    runtime's loop at the build rate and at another rate."""
    from calib import integration, orientation
    from pipeline.orientation import initial_quaternion

    b = small_batch
    d = jax.tree_util.tree_map(lambda a: a[0], b.data)
    rng = np.random.default_rng(0)
    w = jnp.asarray(rng.uniform(0.0, 1.0, d.acc.shape[0]))
    bias = orientation.gyro_bias(d.gyr, d.init_mask)
    init_acc = np.asarray(d.acc)[np.asarray(d.init_mask) > 0].mean(axis=0)
    for fs in (FS, FS * 1.01):
        q0 = orientation.initial_quaternion(d.q_init, d.dq_init_dfs, d.fs_build, fs)
        ref = initial_quaternion(init_acc, fs)
        assert 2 * np.arccos(min(1.0, abs(float(np.dot(np.asarray(q0), ref))))) < 2e-6

    def fused(fs, w):
        q0 = orientation.initial_quaternion(d.q_init, d.dq_init_dfs, d.fs_build, fs)
        u, c, _ = integration.strapdown(
            q0, d.gyr - bias, d.acc, w, fs, kp_stance=0.5, kp_motion=0.0
        )
        return integration.remove_drift(u, c, w, jnp.zeros_like(u), d.valid)

    def staged(fs, w):
        q0 = orientation.initial_quaternion(d.q_init, d.dq_init_dfs, d.fs_build, fs)
        q = orientation.mahony(d.acc, d.gyr - bias, fs, w, q_init=q0, kp_stance=0.5, kp_motion=0.0)
        return integration.integrate(integration.earth_acceleration(q, d.acc), w, fs, d.valid)[0]

    args = (jnp.asarray(FS), w)
    tangents = (jnp.asarray(1.0), jnp.asarray(rng.normal(size=w.shape)))
    (va, ta), (vb, tb) = (jax.jvp(f, args, tangents) for f in (fused, staged))
    assert np.abs(np.asarray(va - vb)).max() < 1e-9 * np.abs(np.asarray(vb)).max()
    assert np.abs(np.asarray(ta - tb)).max() < 1e-7 * np.abs(np.asarray(tb)).max()


def test_a_recording_of_several_bouts_is_refused_with_a_clear_error():
    """A rest of 5 s or more inside a recording splits it into bouts: the fit refuses it
    with a FitError (recorded per subject by a cohort, skipped as a rebuild candidate)."""
    from pipeline.errors import FitError

    a, b = _walk(seed=0), _walk(seed=1, rest_s=6.0)
    rec = LegRecording(
        np.vstack([a.acc_m_s2, b.acc_m_s2]), np.vstack([a.gyr_rad_s, b.gyr_rad_s]), FS, "left"
    )
    with pytest.raises(FitError, match="walking bouts"):
        build_batch([(LegKey("two", "1", "left", ""), rec, FS, LegParams())])
