"""The verdicts of experiments/reproduce_table1.py: the seed's Table 1 against itself, and
tables that break each part of its pattern."""

from __future__ import annotations

import pandas as pd
import pytest

from tests.conftest import SHARED_DATA, experiment

T = experiment("reproduce_table1")


def _as_ours(table: list[tuple]) -> pd.DataFrame:
    """A Table 1 in agreement.csv's columns, under-reading (the seed prints magnitudes and
    says the right IMU under-estimates)."""
    df = pd.DataFrame(table, columns=T.SEED_COLUMNS)
    df["eps_mean_mm"] = -df["eps_mean_mm"]
    df["eps_mean_pct"] = -df["eps_mean_pct"]
    return df.assign(mae_mm=df["eps_mean_mm"].abs(), icc=0.9)


def test_the_seeds_own_table_reproduces_every_cell_and_its_pattern():
    ours = _as_ours(T.SEED_TABLE1)
    c = T.cell_verdicts(ours)
    assert len(c) == 9 and c["mean_ok"].all() and c["sd_ok"].all()
    assert all(holds for _, holds, _ in T.pattern_verdicts(ours))


def test_a_cell_outside_the_seeds_ranges_is_not_reproduced():
    rows = [list(r) for r in T.SEED_TABLE1]
    rows[0][5], rows[3][7] = 0.3, 1.2  # left healthy mean 0.3 %; right healthy SD 1.2 %
    rows[4][5] = 5.8  # right stroke mean 5.8 %
    c = T.cell_verdicts(_as_ours([tuple(r) for r in rows])).set_index(["side", "group"])
    assert not c.loc[("left", "healthy"), "mean_ok"]
    assert not c.loc[("right", "healthy"), "sd_ok"] and c.loc[("right", "healthy"), "mean_ok"]
    assert not c.loc[("right", "hemiparetic"), "mean_ok"]
    assert c.loc[("left", "hemiparetic"), "mean_ok"] and c.loc[("left", "hemiparetic"), "sd_ok"]


def test_the_pattern_fails_when_the_left_stroke_leg_is_worst_or_the_right_over_reads():
    rows = [list(r) for r in T.SEED_TABLE1]
    rows[1][5] = 6.0  # left stroke leg worse than the right's 5.7 %
    claims = dict((c, h) for c, h, _ in T.pattern_verdicts(_as_ours([tuple(r) for r in rows])))
    assert not claims["the right stroke leg is worst"]
    assert not claims["the left IMU is more accurate in both groups"]
    assert claims["the right IMU under-reads"]
    over = _as_ours(T.SEED_TABLE1)
    right = over["side"] == "right"
    over.loc[right, "eps_mean_pct"] = -over.loc[right, "eps_mean_pct"]
    claims = dict((c, h) for c, h, _ in T.pattern_verdicts(over))
    assert not claims["the right IMU under-reads"]


@pytest.mark.slow
def test_the_experiment_prints_every_section_and_a_verdict(capsys):
    """End to end on one walk per subject (the figures themselves depend on the simulator,
    which is being changed: they are not asserted here)."""
    assert T.main(["--trials", "1"]) == 0
    out = capsys.readouterr().out
    for part in (
        "1. Table 1 on the paper preset",
        "3. The simulator beside the real shank",
        "4. Table 1 with the bracelets",
        "Verdict:",
        "the right stroke leg is worst",
    ):
        assert part in out
    assert ("2. The real shank" in out) == (
        SHARED_DATA / "neura-sparse-sample" / "rawimu" / "serials.csv"
    ).exists()
