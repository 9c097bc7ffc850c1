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
