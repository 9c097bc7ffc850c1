"""The JAX twin against the runtime, stage by stage: one table of ``STAGES x CASES``.

Every stage of the twin (:mod:`calib`) is compared with the same stage of the runtime
(:mod:`pipeline`) on every case, in the hard limit (stance temperature ``HARD_T``) at the
values the twin's structure was built at. The twin's stages are those its production
path runs (:func:`calib.process.process_leg`), plus its staged orientation
(:func:`calib.orientation.estimate_orientation`), which production runs fused with the
integration (:func:`calib.integration.strapdown`; the two are compared with their
derivatives in ``tests/test_twin.py``).

Tolerances (:data:`TOL`) are what the twin reaches, with a margin of about a hundred (the
measured largest differences are stated next to each): 1e-10 m on positions and stride
lengths. An injected scale error of 2e-5 (at least 3.2e-5 m on some stride or position of
every case) fails the table
(:func:`test_the_table_catches_a_scale_error_of_2e_5`). Off the build point, where the
twin's structure is kept and the runtime recomputed, the agreement has its own stated
tolerance (:func:`test_parity_at_other_parameter_values`).

Two batches share the table: the pivot-aware update (simulated shank legs) and the plain
update (simulated foot legs and the real recordings); each is one compiled function,
evaluated once for the table.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SHARED_DATA

from pipeline.integration import earth_acceleration, integrate, pivot_velocity
from pipeline.io import read_imu
from pipeline.orientation import estimate_orientation, gyro_bias
from pipeline.params import LegParams
from pipeline.process import contacts_of, pivot_vector, process_leg, stance_signals
from pipeline.stance import detect_stance, detect_still
from pipeline.strides import swing_interior
from pipeline.types import LegRecording

jax = pytest.importorskip("jax")
from calib import integration, orientation, stance  # noqa: E402
from calib._jax import jnp  # noqa: E402
from calib.batch import LegKey, build_batch  # noqa: E402
from calib.process import LegValues, rate_gate  # noqa: E402
from calib.process import process_leg as twin_process_leg  # noqa: E402

HARD_T = 1e-8  # m/s^2: sigmoid weights are 0 or 1 to double precision but within 4e-7

#: Largest difference, twin minus runtime, each stage may show over the table: about a
#: hundred times what it measured (largest over the cases, in the comments).
TOL = {
    "stance": 1e-12,  # weight minus mask (1.4e-20); filtered magnitude, m/s^2 (2.5e-14)
    "orientation": 1e-12,  # quaternion components, about half the angle in rad (6.2e-15)
    "velocity": 1e-11,  # m/s (1.5e-13)
    "position": 1e-10,  # m (9.2e-13, gaitmap MS)
    "strides": 1e-10,  # m: lengths 3D (3.0e-13), horizontal (4.5e-13), end (8.4e-13)
}

STAGES = ("stance", "orientation", "velocity", "position", "events", "strides")

SIM_CASES = [
    f"sim {mount} {subject} {side}"
    for mount in ("shank", "foot")
    for subject in ("H01", "S01")
    for side in ("left", "right")
]
REAL_CASES = [
    "ximu straight 6-26 s",
    "ximu stairs 5-53 s",
    "ngimu loop",
    "gaitmap healthy left",
    "gaitmap healthy right",
    "gaitmap ms left",
]
#: A leg whose swing holds stance runs at its threshold (paper seed 110, S01 left, T01
#: at 0.87 m/s^2: 62 samples of stance runs inside swings, which the runtime drops).
SWING_CASE = "sim shank seed 110 S01 left T01 at 0.87"
CASES = SIM_CASES + [SWING_CASE] + REAL_CASES

SIM_BUFFER = 6144  # samples: the longest simulated leg (4997) rounded up
REAL_BUFFER = 17408  # samples: the longest real case (NGIMU loop, 16578) rounded up
CONTACTS = 48


def _crop(rec: LegRecording, t0: float, t1: float, fs: float) -> LegRecording:
    s = slice(int(t0 * fs), int(t1 * fs))
    return LegRecording(rec.acc_m_s2[s], rec.gyr_rad_s[s], fs, rec.side)


def _real(name: str):
    """(recording, rate) of a real case, or None where ../shared/data lacks it."""
    files = {
        "ximu straight 6-26 s": "ximu-gait-tracking/straightLine_CalInertialAndMag.csv",
        "ximu stairs 5-53 s": "ximu-gait-tracking/stairsAndCorridor_CalInertialAndMag.csv",
        "ngimu loop": "xio-gait-tracking/short_walk.csv",
        "gaitmap healthy left": "gaitmap-healthy/imu_sample_ic_stride.csv",
        "gaitmap healthy right": "gaitmap-healthy/imu_sample_ic_stride.csv",
        "gaitmap ms left": "gaitmap-ms/imu_sample_ms_left.csv",
    }
    path = SHARED_DATA / files[name]
    if not path.exists():
        return None
    if name.startswith("ximu"):
        t0, t1 = (6, 26) if "straight" in name else (5, 53)
        return _crop(read_imu(path, fs_nominal_hz=256), t0, t1, 256.0), 256.0
    if name == "ngimu loop":
        return read_imu(path), 398.313
    side = "right" if name.endswith("right") else "left"
    return read_imu(path, side=side), 102.4


def _sim_cases():
    """Name -> (recording, rate, settings) of the simulated cases."""
    from pipeline.sim import simulate_study

    out = {}
    for mount in ("shank", "foot"):
        sim = simulate_study("paper", seed=0, mount=mount, n_trials=1)
        zupt = "pivot" if mount == "shank" else "plain"
        for t in sim.study.trials:
            for side in ("left", "right"):
                out[f"sim {mount} {t.subject} {side}"] = (t.leg(side), 256.0, LegParams(zupt=zupt))
    sim = simulate_study("paper", seed=110, mount="shank", n_trials=1)
    (t,) = [t for t in sim.study.trials if t.subject == "S01" and t.trial == "T01"]
    out[SWING_CASE] = (
        t.leg("left"),
        256.0,
        LegParams(zupt="pivot", stationary_threshold_m_s2=0.87),
    )
    return out


def _twin_stages(data, values: LegValues, temperature_m_s2, s):
    """Every stage output of the twin on one leg: production's, and the staged
    orientation."""
    leg = twin_process_leg(data, values, temperature_m_s2, s)
    w, sinfo = stance.detect_stance(
        data.mag_ext_m_s2,
        values.fs_hz,
        values.threshold_m_s2,
        edges=data.edges,
        hp_cutoff_hz=s.hp_cutoff_hz,
        lp_cutoff_hz=s.lp_cutoff_hz,
        edge=s.filter_edge,
        temperature_m_s2=temperature_m_s2,
        **rate_gate(data, temperature_m_s2, s),
    )
    w = jnp.where(data.swing, 0.0, w)
    q, oinfo = orientation.estimate_orientation(
        data.acc_m_s2,
        data.gyr_rad_s,
        values.fs_hz,
        leg.stance,
        init=data.init,
        kp_stance=s.kp_stance,
        kp_motion=s.kp_motion,
    )
    pivot_r = data.pivot_r_m if s.zupt == "pivot" else None
    res, _ = integration.strapdown(
        data.acc_m_s2,
        data.gyr_rad_s - oinfo.gyr_bias_rad_s,
        values.fs_hz,
        leg.stance,
        q_init=oinfo.q_init,
        kp_stance=s.kp_stance,
        kp_motion=s.kp_motion,
        valid=data.valid,
        scale=values.scale,
        pivot_r_m=pivot_r,
    )
    return {
        "magnitude": sinfo.magnitude_m_s2,
        "weight": w,
        "stance": leg.stance,
        "orientation": q,
        "velocity": res.velocity_m_s,
        "position": leg.position_m,
        "contacts": leg.contacts,
        "stride_mask": data.stride_mask,
        "strides": leg.strides,
    }


_twin_batch = jax.jit(jax.vmap(_twin_stages, in_axes=(0, 0, None, None)), static_argnums=3)


def _runtime_stages(rec: LegRecording, fs: float, p: LegParams):
    """Every stage output of the runtime on one leg (one bout): the stage functions one
    after another, and :func:`pipeline.process.process_leg` for the events and strides."""
    acc, gyr = rec.acc_m_s2, rec.gyr_rad_s
    res = process_leg(acc, gyr, fs, p)
    assert res.bouts.shape[0] == 1
    still = detect_still(
        acc,
        gyr,
        fs,
        window_s=p.still_window_s,
        gyr_rad_s_max=p.still_gyr_rad_s,
        acc_m_s2_max=p.still_acc_m_s2,
    )
    mask, sinfo = detect_stance(
        acc,
        fs,
        p.stationary_threshold_m_s2,
        hp_cutoff_hz=p.hp_cutoff_hz,
        lp_cutoff_hz=p.lp_cutoff_hz,
        edge=p.filter_edge,
        gyr_rad_s=gyr,
        gyr_threshold_rad_s=p.stationary_gyr_rad_s,
        gyr_bias_rad_s=gyro_bias(gyr, still),
    )
    # stance runs inside a swing are no zero-velocity periods
    _, ic = contacts_of(acc, mask, fs, p)
    swing = swing_interior(ic, mask, fs, search_s=p.ic_search_s)
    np.testing.assert_array_equal(swing, res.swing)
    mask = mask & ~swing
    np.testing.assert_array_equal(mask, res.stance)
    q, oinfo = estimate_orientation(
        acc,
        gyr,
        fs,
        mask,
        still=still,
        method=p.ahrs,
        kp_init=p.kp_init,
        kp_stance=p.kp_stance,
        kp_motion=p.kp_motion,
        init_iterations=p.init_iterations,
        init_rest_max_s=p.init_rest_max_s,
    )
    vref = None
    if p.zupt == "pivot":
        r = pivot_vector(p, acc, oinfo.init_rest)
        vref = pivot_velocity(q, gyr - oinfo.gyr_bias_rad_s, r)
    ires = integrate(earth_acceleration(q, acc), mask, fs, scale=p.scale, stance_velocity_m_s=vref)
    # the stages one after another are the runtime's process_leg
    np.testing.assert_array_equal(ires.position_m, res.position_m)
    return {
        "magnitude": sinfo.magnitude_m_s2,
        "stance": mask,
        "orientation": q,
        "velocity": ires.velocity_m_s,
        "position": res.position_m,
        "contacts": res.contacts,
        "strides": res.strides,
    }


class _Table:
    """Runtime and twin outputs of every available case, computed once."""

    def __init__(self):
        sims = _sim_cases()
        self.cases = {}  # name -> (recording, rate, params)
        for name in CASES:
            if name in sims:
                self.cases[name] = sims[name]
            elif (rec_fs := _real(name)) is not None:
                self.cases[name] = (*rec_fs, LegParams(zupt="plain"))
        self.runtime = {name: _runtime_stages(*c) for name, c in self.cases.items()}
        self.batches = {}
        for zupt, buffer in (("pivot", SIM_BUFFER), ("plain", REAL_BUFFER)):
            names = [n for n, c in self.cases.items() if c[2].zupt == zupt]
            legs = [(LegKey(n, "1", self.cases[n][0].side, ""), *self.cases[n]) for n in names]
            b = build_batch(legs, n_buffer=buffer, n_contacts=CONTACTS)
            self.batches[zupt] = (names, b)
        self.twin = self.evaluate()

    def values(self, names, scale=1.0, changes=None) -> LegValues:
        """The build values of the cases ``names``, the scale times ``scale``; ``changes``
        maps a case name to a :class:`pipeline.params.LegParams` to take instead."""
        changes = changes or {}
        p = [changes.get(n, self.cases[n][2]) for n in names]
        fs = [changes[n].fs_effective_hz if n in changes else self.cases[n][1] for n in names]
        return LegValues(
            jnp.asarray([q.stationary_threshold_m_s2 for q in p]),
            jnp.asarray(fs),
            jnp.asarray([q.scale * scale for q in p]),
        )

    def evaluate(self, scale=1.0, changes=None):
        """Twin outputs per case name, at the build values (the scale times ``scale``, and
        ``changes`` as in :meth:`values`)."""
        out = {}
        for names, b in self.batches.values():
            v = self.values(names, scale, changes)
            stages = _twin_batch(b.data, v, HARD_T, b.settings)
            for i, n in enumerate(names):
                out[n] = jax.tree_util.tree_map(lambda a, i=i: np.asarray(a[i]), stages)
        return out


@pytest.fixture(scope="module")
def table():
    return _Table()


def _errors(stage: str, tw: dict, rt: dict) -> dict[str, float]:
    """Largest differences of one stage on one case, by quantity."""
    n = rt["stance"].shape[0]
    if stage == "stance":
        return {
            "weight": np.abs(tw["stance"][:n] - rt["stance"]).max(),
            "weight (stage alone)": np.abs(tw["weight"][:n] - rt["stance"]).max(),
            "magnitude": np.abs(tw["magnitude"][:n] - rt["magnitude"]).max(),
        }
    if stage == "orientation":
        q_tw, q_rt = tw["orientation"][:n], rt["orientation"]
        return {"q": min(np.abs(q_tw - q_rt).max(), np.abs(q_tw + q_rt).max())}
    if stage in ("velocity", "position"):
        return {stage: np.abs(tw[stage][:n] - rt[stage]).max()}
    if stage == "events":
        k = rt["contacts"].size
        same = np.array_equal(tw["contacts"][:k], rt["contacts"])
        return {"contacts": 0.0 if same else np.inf}
    s_tw, s_rt = tw["strides"], rt["strides"]
    k = s_rt.n
    has = np.isfinite(s_rt.length_m)  # no_stance/no_contact strides have no length
    return {
        "length": np.abs(s_tw.length_m[:k][has] - s_rt.length_m[has]).max(initial=0.0),
        "horizontal": np.abs(s_tw.length_horizontal_m[:k][has] - s_rt.length_horizontal_m[has]).max(
            initial=0.0
        ),
        "climb": np.abs(s_tw.climb_m[:k][has] - s_rt.climb_m[has]).max(initial=0.0),
        "final position": np.abs(s_tw.final_position_m - rt["position"][-1]).max(),
    }


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("stage", STAGES)
def test_twin_equals_runtime(table, stage, case):
    if case not in table.cases:
        pytest.skip(f"real recording of {case!r} not found under {SHARED_DATA}")
    tw, rt = table.twin[case], table.runtime[case]
    err = _errors(stage, tw, rt)
    if stage == "events":
        assert err["contacts"] == 0.0, "the twin's contacts are not the runtime's"
        k = rt["contacts"].size
        assert int(tw["stride_mask"].sum()) == k - 1
        assert rt["strides"].n >= (4 if case.startswith("sim") else 5), "too few strides"
        return
    assert max(err.values()) <= TOL[stage], err
    if stage == "strides":
        s_tw, s_rt = tw["strides"], rt["strides"]
        k = s_rt.n
        for name in ("i_start", "i_end", "i_length_start", "i_length_end"):
            np.testing.assert_array_equal(getattr(s_tw, name)[:k], getattr(s_rt, name))
        for name in ("duration_s", "zero_velocity_s", "moving_s"):
            d = np.abs(getattr(s_tw, name)[:k] - getattr(s_rt, name)).max()
            assert d <= 1e-12, (name, d)
        has = np.isfinite(s_rt.length_m)
        np.testing.assert_array_equal(s_tw.has_length[:k], has)
        assert (
            np.abs(s_tw.speed_m_s[:k][has] - s_rt.speed_m_s[has]).max(initial=0) <= TOL["strides"]
        )
        assert not s_tw.mask[k:].any() and s_tw.mask[:k].all()


def test_the_table_holds_a_swing_with_stance_runs(table):
    """The swing case is what it is named for: the runtime drops stance runs inside a
    swing there (and the table above holds the twin to it)."""
    rec, rate, p = table.cases[SWING_CASE]
    raw = stance_signals(rec.acc_m_s2, rec.gyr_rad_s, rate, p)[0]
    res = process_leg(rec.acc_m_s2, rec.gyr_rad_s, rate, p)
    assert (raw & res.swing).sum() >= 5 and not (res.stance & res.swing).any()


def test_the_table_catches_a_scale_error_of_2e_5(table):
    """Positions and stride lengths with the scale off by 2e-5 fail the table on every
    case (the tolerance is tight enough to see it)."""
    wrong = table.evaluate(scale=1.0 + 2e-5)
    for case in table.cases:
        for stage in ("position", "strides"):
            err = _errors(stage, wrong[case], table.runtime[case])
            assert max(err.values()) > TOL[stage], (case, stage, err)


@pytest.mark.parametrize("case", ["ximu straight 6-26 s", "sim shank S01 left"])
def test_parity_at_other_parameter_values(table, case):
    """The structure was fixed at the defaults; the hard limit still follows the runtime
    when the threshold, rate and scale change (as long as the contacts stay the same).

    Off the build point the twin's AHRS start is a first-order expansion in the rate
    (:func:`calib.orientation.initial_quaternion`) and its contacts are those of the
    build, so it is held to looser tolerances than the table's: stride lengths within
    5 mm, their median within 1 mm (measured: x-IMU 0.15 mm, simulated shank 0.7 um).
    """
    if case not in table.cases:
        pytest.skip(f"real recording of {case!r} not found under {SHARED_DATA}")
    rec, rate, params = table.cases[case]
    new = params.replace(stationary_threshold_m_s2=0.55, scale=0.97, fs_effective_hz=rate * 1.003)
    tw = table.evaluate(changes={case: new})[case]
    ref = process_leg(rec.acc_m_s2, rec.gyr_rad_s, new.fs_effective_hz, new)
    k = ref.strides.n
    assert np.array_equal(ref.contacts, tw["contacts"][: k + 1])
    d = np.abs(tw["strides"].length_m[:k] - ref.strides.length_m)
    assert d.max() < 5e-3 and np.median(d) < 1e-3, d.max()
