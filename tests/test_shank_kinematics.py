"""The shank's points, ankle to knee, real and simulated (experiments/shank_kinematics.py).

On ``../shared/data/neura-sparse-sample`` (skipped when absent): the real knee, hung from the
hip by the thigh, accelerates less than half as hard as the ankle (measured p99 8.6-9.0
against 17.8-20.8 m/s^2); the simulator at the same walker's gait throws its knee about as
hard as its ankle (27 against 26 m/s^2), the cause of its 3 g shank readings; at toe off
the real knee moves level while the ankle rises at 0.8 m/s, the simulated knee drops and
its ankle has stopped rising. Both are xfails until the simulator's leg moves as one
(issue 16).
"""

from __future__ import annotations

import pytest

from tests.conftest import SHARED_DATA, experiment, shared_file

E = experiment("shank_kinematics")


@pytest.fixture(scope="module")
def kin():
    shared_file("neura-sparse-sample/vicon/S02-Trial-Walk-1.csv")
    return E.table(SHARED_DATA).set_index("source")


def _real(kin):
    return kin[kin.index.str.startswith("real")]


def _matched(kin):
    return kin.loc["sim, the real walker's gait"]


def test_a_real_knee_accelerates_less_than_half_as_hard_as_the_ankle(kin):
    for _, leg in _real(kin).iterrows():
        assert leg["acc_p99_m_s2@1"] < 0.6 * leg["acc_p99_m_s2@0"]
        # and the acceleration falls steadily up the shank
        shares = [f"acc_p99_m_s2@{s:g}" for s in E.SHARES]
        assert all(leg[a] > leg[b] for a, b in zip(shares[:-1], shares[1:], strict=True))


def test_the_simulated_walker_walks_the_real_walkers_gait(kin):
    real, sim = _real(kin), _matched(kin)
    assert sim["stride_m"] == pytest.approx(real["stride_m"].mean(), rel=0.02)
    assert sim["stride_s"] == pytest.approx(real["stride_s"].mean(), rel=0.02)


@pytest.mark.xfail(
    strict=True,
    reason="the simulator's shank pitch and ankle path are designed apart: at the real "
    "walker's gait its knee accelerates 27 m/s^2 (p99), the real knees 8.6-9.0 (issue 16)",
)
def test_the_simulated_knee_accelerates_like_a_real_knee(kin):
    assert _matched(kin)["acc_p99_m_s2@1"] <= 1.5 * _real(kin)["acc_p99_m_s2@1"].max()


def test_at_toe_off_a_real_knee_moves_level_while_the_ankle_rises(kin):
    # measured: knee vertical +0.07 m/s on both legs, ankle +0.80 and +0.81 m/s
    for _, leg in _real(kin).iterrows():
        assert leg["n_toe_offs"] >= 5
        assert abs(leg["to_knee_vz_m_s"]) < 0.2
        assert leg["to_ankle_vz_m_s"] > 0.5


@pytest.mark.xfail(
    strict=True,
    reason="at toe off the simulated ankle has stopped rising (-0.05 m/s; real +0.80) and "
    "the knee drops at -0.52 m/s (real +0.07): the swing's vertical path starts late (issue 16)",
)
def test_at_toe_off_the_simulated_knee_moves_level_and_the_ankle_rises(kin):
    sim = _matched(kin)
    assert abs(sim["to_knee_vz_m_s"]) < 0.2 and sim["to_ankle_vz_m_s"] > 0.5
