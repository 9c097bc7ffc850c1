"""The JAX twin on its own: gradients against finite differences, edge cases, the fused
strapdown against the stages one after another, errors, and no recompilation for new
parameter values. Its parity with the runtime is the table of ``tests/test_parity.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.constants import GRAVITY_M_S2
from pipeline.params import LegParams
from pipeline.process import process_leg
from pipeline.types import LegRecording

jax = pytest.importorskip("jax")
from calib._jax import jnp  # noqa: E402
from calib.batch import LegKey, batch_jacobian, batch_outputs, build_batch  # noqa: E402

HARD_T = 1e-6  # m/s^2: sigmoid weights are 0 or 1 to double precision but within 1e-5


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


def test_no_recompile_for_new_values(small_batch):
    b = small_batch
    x, index = _small_x()
    batch_outputs(b.data, x, index, HARD_T, b.settings)
    before = batch_outputs._cache_size()
    x2, _ = _small_x(thr=0.6, fs=FS * 1.01, scale=1.05)
    batch_outputs(b.data, x2, index, 0.05, b.settings)
    assert batch_outputs._cache_size() == before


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
    """The fused scan that production runs (AHRS, gravity removal, velocity recurrence,
    drift removal, position) against the stage functions run in turn, with their
    derivatives; and the AHRS start against the runtime's loop at the build rate and at
    another rate."""
    from calib import integration, orientation
    from pipeline.orientation import initial_quaternion

    b = small_batch
    s = b.settings
    d = jax.tree_util.tree_map(lambda a: a[0], b.data)
    rng = np.random.default_rng(0)
    w = jnp.asarray(rng.uniform(0.0, 1.0, d.acc_m_s2.shape[0]))
    init_acc = np.asarray(d.acc_m_s2)[np.asarray(d.init.mask) > 0].mean(axis=0)
    for fs in (FS, FS * 1.01):
        q0 = orientation.initial_orientation(d.gyr_rad_s, fs, init=d.init).q_init
        ref = initial_quaternion(init_acc, fs)
        assert 2 * np.arccos(min(1.0, abs(float(np.dot(np.asarray(q0), ref))))) < 2e-6

    def fused(fs, w):
        start = orientation.initial_orientation(d.gyr_rad_s, fs, init=d.init)
        res, _ = integration.strapdown(
            d.acc_m_s2,
            d.gyr_rad_s - start.gyr_bias_rad_s,
            fs,
            w,
            q_init=start.q_init,
            kp_stance=s.kp_stance,
            kp_motion=s.kp_motion,
            valid=d.valid,
            scale=1.02,
        )
        return res

    def staged(fs, w):
        q, _ = orientation.estimate_orientation(
            d.acc_m_s2,
            d.gyr_rad_s,
            fs,
            w,
            init=d.init,
            kp_stance=s.kp_stance,
            kp_motion=s.kp_motion,
        )
        a_e = integration.earth_acceleration(q, d.acc_m_s2)
        return integration.integrate(a_e, w, fs, valid=d.valid, scale=1.02)

    args = (jnp.asarray(FS), w)
    tangents = (jnp.asarray(1.0), jnp.asarray(rng.normal(size=w.shape)))
    (ra, ta), (rb, tb) = (jax.jvp(f, args, tangents) for f in (fused, staged))
    for name in ("velocity_m_s", "position_m"):
        va, vb = np.asarray(getattr(ra, name)), np.asarray(getattr(rb, name))
        dta, dtb = np.asarray(getattr(ta, name)), np.asarray(getattr(tb, name))
        assert np.abs(va - vb).max() < 1e-9 * np.abs(vb).max(), name
        assert np.abs(dta - dtb).max() < 1e-7 * np.abs(dtb).max(), name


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


def test_the_twin_refuses_what_it_cannot_run_with_the_package_errors():
    """Each refusal of the twin's set-up is a :class:`pipeline.errors.GaitcalError`
    (exit code 2 on the command line), with its message."""
    from pipeline.errors import FitError, InputError

    walk = _walk()
    key = LegKey("walk", "1", "left", "")
    # an AHRS the twin does not implement (reachable with calibrate's LegParams base)
    with pytest.raises(InputError, match="'mahony' AHRS only"):
        build_batch([(key, walk, FS, LegParams(ahrs="vqf"))])
    # more contacts than slots (a fit's rebuild at values that find more contacts)
    with pytest.raises(FitError, match="contacts do not fit in 2 slots"):
        build_batch([(key, walk, FS, LegParams())], n_contacts=2)
    with pytest.raises(FitError, match="shorter than the recording"):
        build_batch([(key, walk, FS, LegParams())], n_buffer=100)
    with pytest.raises(FitError, match="no legs to batch"):
        build_batch([])
    with pytest.raises(FitError, match="same non-fitted settings"):
        build_batch([(key, walk, FS, LegParams()), (key, walk, FS, LegParams(zupt="pivot"))])
