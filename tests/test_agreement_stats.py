"""Table 1 statistics against published values and reference implementations.

- Bland and Altman (1986, Lancet 327:307): Wright against mini Wright peak flow meters,
  first readings of 17 subjects: mean difference -2.1 l/min, SD 38.8 l/min;
- Pearson's r against ``scipy.stats.pearsonr``;
- ICC(A,1) and its 95 % CI against pingouin's ``intraclass_corr`` (row ``ICC(A,1)``;
  pingouin rounds its CI to two decimals).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps

from pipeline.agreement.stats import (
    AGREEMENT_COLUMNS,
    LOA_Z,
    agreement,
    agreement_markdown,
    agreement_table,
    icc_a1,
)

# Bland & Altman 1986, Table 1: first reading of each meter (l/min)
WRIGHT = np.array(
    [494, 395, 516, 434, 476, 557, 413, 442, 650, 433, 417, 656, 267, 478, 178, 423, 427.0]
)
MINI = np.array(
    [512, 430, 520, 428, 500, 600, 364, 380, 658, 445, 432, 626, 260, 477, 259, 350, 451.0]
)


def test_bland_altman_1986_values():
    # agreement() takes metres and reports mm: feed l/min / 1000 to read l/min back
    a = agreement(WRIGHT / 1000, MINI / 1000)
    assert a.n == 17
    assert round(a.eps_mean_mm, 1) == -2.1
    assert round(a.eps_sd_mm, 1) == 38.8
    assert a.loa_low_mm == pytest.approx(a.eps_mean_mm - 1.96 * a.eps_sd_mm)
    assert a.loa_high_mm == pytest.approx(a.eps_mean_mm + 1.96 * a.eps_sd_mm)
    assert LOA_Z == 1.96


def _fixed(seed=7, n=40):
    rng = np.random.default_rng(seed)
    ref = rng.normal(1.2, 0.15, n)
    imu = 0.97 * ref + 0.02 + rng.normal(0, 0.03, n)
    return imu, ref


def test_pearson_and_discrepancies_against_scipy_and_numpy():
    imu, ref = _fixed()
    a = agreement(imu, ref)
    assert a.r == pytest.approx(sps.pearsonr(imu, ref).statistic, rel=1e-12)
    eps = imu - ref
    assert a.eps_mean_mm == pytest.approx(1000 * eps.mean(), rel=1e-12)
    assert a.eps_sd_mm == pytest.approx(1000 * eps.std(ddof=1), rel=1e-12)
    assert a.eps_mean_pct == pytest.approx(np.mean(100 * eps / ref), rel=1e-12)
    assert a.eps_sd_pct == pytest.approx(np.std(100 * eps / ref, ddof=1), rel=1e-12)
    assert a.mae_mm == pytest.approx(1000 * np.abs(eps).mean(), rel=1e-12)
    assert a.imu_mean_m == pytest.approx(imu.mean())
    assert a.ref_mean_m == pytest.approx(ref.mean())


# pingouin 0.7 calls DataFrame.dropna(inplace=True), which pandas 3.1 deprecates
@pytest.mark.filterwarnings("ignore:The inplace keyword:Warning")
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_icc_against_pingouin(seed):
    pg = pytest.importorskip("pingouin")
    imu, ref = _fixed(seed, n=25 + 5 * seed)
    n = imu.size
    long = pd.DataFrame(
        {
            "stride": np.r_[np.arange(n), np.arange(n)],
            "system": ["imu"] * n + ["mocap"] * n,
            "length": np.r_[imu, ref],
        }
    )
    table = pg.intraclass_corr(long, targets="stride", raters="system", ratings="length")
    row = table.set_index("Type").loc["ICC(A,1)"]
    icc, lo, hi = icc_a1(imu, ref)
    assert icc == pytest.approx(row["ICC"], rel=1e-10)
    ci = row["CI95"]
    assert lo == pytest.approx(ci[0], abs=0.005 + 1e-12)  # pingouin rounds to 2 decimals
    assert hi == pytest.approx(ci[1], abs=0.005 + 1e-12)
    assert agreement(imu, ref).icc == icc


def test_icc_is_one_for_identical_and_penalises_bias():
    _, ref = _fixed()
    assert icc_a1(ref, ref)[0] == pytest.approx(1.0)
    # absolute agreement: a constant offset lowers ICC(A,1) but not Pearson's r
    a = agreement(ref + 0.2, ref)
    assert a.r == pytest.approx(1.0)
    assert a.icc < 0.7


def test_small_samples_give_nan_not_errors():
    a = agreement(np.array([1.0]), np.array([1.1]))
    assert a.n == 1 and np.isnan(a.r) and np.isnan(a.eps_sd_mm) and np.isnan(a.icc)
    assert a.eps_mean_mm == pytest.approx(-100.0)
    e = agreement(np.zeros(0), np.zeros(0))
    assert e.n == 0 and np.isnan(e.eps_mean_mm)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0.3, 2.0), st.floats(-0.2, 0.2)), min_size=3, max_size=30),
    # shifted reference lengths stay stride lengths (>= 0.05 m): at 0 the percentage
    # error is undefined, which is not what this test is about
    st.floats(-0.25, 0.5),
)
def test_shifting_both_keeps_mm_discrepancies(pairs, shift):
    ref = np.array([p[0] for p in pairs])
    imu = ref + np.array([p[1] for p in pairs])
    a = agreement(imu, ref)
    b = agreement(imu + shift, ref + shift)
    assert b.eps_mean_mm == pytest.approx(a.eps_mean_mm, abs=1e-6)
    assert b.mae_mm == pytest.approx(a.mae_mm, abs=1e-6)
    # ICC(A,1) treats the two systems alike
    assert icc_a1(imu, ref)[0] == pytest.approx(icc_a1(ref, imu)[0], nan_ok=True, abs=1e-12)


def _strides():
    rng = np.random.default_rng(3)
    rows = []
    for group, n in (("healthy", 12), ("hemiparetic", 15)):
        for side in ("left", "right"):
            ref = rng.normal(1.0, 0.1, n)
            rows.append(
                pd.DataFrame(
                    {
                        "side": side,
                        "group": group,
                        "ref_m": ref,
                        "imu_m": ref * (1.01 if side == "left" else 0.96),
                        "included": np.arange(n) % 5 != 0,
                    }
                )
            )
    return pd.concat(rows, ignore_index=True)


def test_table_layout_counts_and_rows_match_direct_computation():
    df = _strides()
    t = agreement_table(df)
    assert list(t.columns) == AGREEMENT_COLUMNS
    assert list(zip(t.side, t.group, strict=True)) == [
        (s, g) for s in ("left", "right", "both") for g in ("healthy", "hemiparetic", "all")
    ]
    inc = df[df.included]
    for _, row in t.iterrows():
        sel = inc if row.side == "both" else inc[inc.side == row.side]
        sel = sel if row.group == "all" else sel[sel.group == row.group]
        assert row.n == len(sel)
        assert row.eps_mean_pct == pytest.approx(
            agreement(sel.imu_m.values, sel.ref_m.values).eps_mean_pct
        )
    left = t[(t.side == "left") & (t.group == "all")].iloc[0]
    right = t[(t.side == "right") & (t.group == "all")].iloc[0]
    assert left.eps_mean_pct == pytest.approx(1.0)
    assert right.eps_mean_pct == pytest.approx(-4.0)


def test_ungrouped_study_has_only_overall_rows_and_markdown_lists_them():
    df = _strides().assign(group="")
    t = agreement_table(df, length="3d")
    assert set(t.group) == {"all"} and len(t) == 3
    md = agreement_markdown(t, "T")
    assert "**LEFT**" in md and "**RIGHT**" in md and "**LEFT & RIGHT**" in md
    assert "ICC(A,1)" in md and "3d" in md
    assert md.count("| all |") == 3
