"""The jerkage claim's scoring, and the claim table on a small simulated study
(``experiments/jerkage_claim.py``)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest


def _experiment():
    """The experiment script as a module (``experiments/`` is not a package)."""
    path = Path(__file__).resolve().parents[1] / "experiments" / "jerkage_claim.py"
    spec = importlib.util.spec_from_file_location("jerkage_claim", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


_claim = _experiment()
Condition = _claim.Condition
claim_summary = _claim.claim_summary
claim_table = _claim.claim_table
score_detections = _claim.score_detections


def test_scoring_counts_and_timing_by_hand():
    true = np.array([1.0, 2.0, 3.0, 4.0])
    det = np.array([1.02, 2.0, 2.03, 3.3, 4.0 - 0.01])
    s = score_detections(det, true, tolerance_s=0.05)
    # 1.02->1.0, 2.0->2.0 (2.03 is a duplicate: a false positive), 3.3 misses 3.0, 3.99->4.0
    assert (s.tp, s.fp, s.fn) == (3, 2, 1)
    assert s.precision == pytest.approx(3 / 5) and s.recall == pytest.approx(3 / 4)
    assert s.f1 == pytest.approx(2 * 0.6 * 0.75 / (0.6 + 0.75))
    err = np.array([20.0, 0.0, -10.0])
    assert s.timing_mean_ms == pytest.approx(err.mean())
    assert s.timing_sd_ms == pytest.approx(err.std(ddof=1))
    assert s.timing_mae_ms == pytest.approx(np.abs(err).mean())


def test_scoring_empty_inputs():
    s = score_detections(np.zeros(0), np.array([1.0, 2.0]))
    assert (s.tp, s.fp, s.fn) == (0, 0, 2) and s.recall == 0.0 and np.isnan(s.precision)
    s = score_detections(np.array([1.0]), np.zeros(0))
    assert (s.tp, s.fp, s.fn) == (0, 1, 0) and s.precision == 0.0


@pytest.fixture(scope="module")
def table():
    return claim_table(seed=3, n_trials=1, conditions=(Condition("soft", "light", 0.5),))


def test_claim_table_counts_every_true_contact_once(table):
    from pipeline.sim import simulate_study

    sim = simulate_study("paper", seed=3, n_trials=1, floor="soft", heel_strike_scale=0.5)
    n = {"healthy": 0, "paretic": 0, "non-paretic": 0}
    for st in sim.trials:
        for side, lt in st.truth.legs.items():
            cls = (
                "healthy"
                if st.truth.group != "hemiparetic"
                else "paretic"
                if side == st.truth.paretic_side
                else "non-paretic"
            )
            n[cls] += lt.ic_time_s.size
    assert set(zip(table.leg, table.feature, strict=True)) == {
        (leg, f) for leg in n for f in ("jerkage", "acc")
    }
    for _, r in table.iterrows():
        assert r.n_true == n[r.leg]
        assert r.tp + r.fn == r.n_true and r.tp + r.fp == r.n_detected
        assert (r.floor, r.heel_strike) == ("soft", "light")


def test_summary_pools_the_counts(table):
    s = claim_summary(table).set_index("feature")
    for f in ("jerkage", "acc"):
        g = table[table.feature == f]
        assert s.loc[f, "tp"] == g.tp.sum() and s.loc[f, "n_true"] == g.n_true.sum()
        assert s.loc[f, "f1_min"] <= s.loc[f, "f1"] <= s.loc[f, "f1_max"]
