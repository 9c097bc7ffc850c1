"""The demo's before/after report: the same strides compared, the files it writes."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from pipeline.agreement.compare import BEFORE_AFTER_COLUMNS, before_after_table, common_strides
from pipeline.calibration import Calibration, FittedValue


def _strides(shift_s=0.0, bias_m=0.0, drop=(), extra=False) -> pd.DataFrame:
    """Two legs, 6 strides each, 1 s apart; ``drop``: strides not included."""
    rows = []
    for side in ("left", "right"):
        for k in range(6):
            ref = 1.2 + 0.01 * k
            rows.append(
                {
                    "subject": "S",
                    "trial": "T",
                    "side": side,
                    "stride": k,
                    "t_start_mocap_s": k + shift_s,
                    "t_end_mocap_s": k + 1 + shift_s,
                    "ref_length_m": ref,
                    "eps_mm": 1000 * (bias_m + (0.002 if side == "right" else 0.0)),
                    "included": (side, k) not in drop,
                    "captured": True,
                    "stride_flags": "no_stance" if (side, k) in drop else "",
                }
            )
    if extra:  # a stride split in two by a stance found in it: the strides renumber
        rows.append(dict(rows[-1], stride=6, t_start_mocap_s=5.5, t_end_mocap_s=6.0))
    return pd.DataFrame(rows)


def test_common_strides_pairs_by_contacts():
    before = _strides()
    after = _strides(shift_s=0.05, bias_m=0.003, drop={("right", 2)})
    pairs = common_strides(before, after)
    assert len(pairs) == 11  # right stride 2 is not included after
    diff = (pairs["imu_after_m"] - pairs["imu_before_m"]).to_numpy()
    assert diff == pytest.approx(np.full(11, 0.003))
    # a shift beyond the tolerance pairs nothing
    assert common_strides(before, _strides(shift_s=0.4)).empty


def test_before_after_table_on_the_same_strides():
    before = _strides(drop={("left", 0)})
    after = {"mocap": _strides(bias_m=-0.002, drop={("right", 5)})}
    table, common = before_after_table(before, after)
    assert list(table.columns) == BEFORE_AFTER_COLUMNS
    both = table[table.side == "both"].set_index("calibration")
    assert (both["n"] == 10).all()  # the same 10 strides in every row
    assert list(both["n_included"]) == [11, 11]
    r = table.set_index(["calibration", "side"])
    assert r.loc[("none", "right"), "eps_mean_mm"] == pytest.approx(2.0)
    assert r.loc[("mocap", "right"), "eps_mean_mm"] == pytest.approx(0.0, abs=1e-9)
    assert set(common.columns) >= {"imu_none_m", "imu_mocap_m", "ref_length_m"}


def test_before_after_table_without_a_calibration_keeps_the_uncalibrated_strides():
    """No calibration written (every fit refused): the table still compares the
    uncalibrated run's included strides, not none."""
    before = _strides(drop={("left", 0)})
    table, common = before_after_table(before, {})
    r = table.set_index(["calibration", "side"])
    assert list(table["calibration"].unique()) == ["none"]
    assert r.loc[("none", "both"), "n"] == 11 == len(common)
    assert r.loc[("none", "right"), "eps_mean_mm"] == pytest.approx(2.0)


def test_demo_writes_the_table_figure_and_report(tmp_path, capsys):
    from calib.commands.demo import _before_after

    ev0 = SimpleNamespace(strides=_strides())
    evs = {
        "mocap": SimpleNamespace(strides=_strides(bias_m=0.010, drop={("left", 1)})),
        "endpoint": SimpleNamespace(strides=_strides(bias_m=-0.001)),
    }
    cal = Calibration(
        wearers={
            "S": {"left": {"stationary_threshold_m_s2": FittedValue(2.1, None, "not determined")}}
        }
    )
    paths = _before_after(tmp_path, ev0, evs, {"mocap": cal, "endpoint": Calibration()}, ["T"])
    names = {p.name for p in paths}
    assert names == {
        "agreement_before_after.csv",
        "strides_before_after.csv",
        "agreement_before_after.png",
        "report.md",
    }
    out = capsys.readouterr().out
    assert "11 strides compared in every row" in out
    # the count differs: said why, per leg
    assert "6 strides, 5 included; left out: 1 flagged no_stance" in out
    # mocap moved the left bias from 0 to +10 mm (0.8 % of stride, beyond calibrate's
    # held-out rule): said, with the figures and the value the file holds
    assert "mocap worsens the left (|mean| 0.00 -> 0.81 % (by more than 0.50 %)" in out
    assert "S left stationary_threshold_m_s2 2.1" in out
    # endpoint moved it by 1 mm: within the rule's noise, said as such, not as worse
    assert "endpoint worsens" not in out
    assert "endpoint: on the left leg the change is within the noise of these strides" in out
    report = (tmp_path / "report.md").read_text()
    assert "| mocap | left |" in report and "**endpoint**" in report
    table = pd.read_csv(tmp_path / "agreement_before_after.csv")
    assert np.isfinite(table["eps_mean_mm"]).all()


def test_an_objective_without_a_calibration_is_named_in_the_report(tmp_path, capsys):
    """An objective whose fit determined nothing writes no file; the report says why."""
    from calib.commands.demo import _before_after

    ev0 = SimpleNamespace(strides=_strides())
    evs = {"mocap": SimpleNamespace(strides=_strides(bias_m=0.001))}
    reason = "no value is determined by the data: BR01-R:right:scale: ..."
    _before_after(tmp_path, ev0, evs, {"mocap": Calibration()}, ["T"], {"endpoint": reason})
    report = (tmp_path / "report.md").read_text()
    assert "**endpoint** (" in report and f"no calibration written: {reason}" in report
    assert "| endpoint |" not in report  # no row for what was not fitted


def test_a_bias_removed_with_a_slightly_wider_sd_is_not_called_noise():
    """Figures of an earlier demo (paper seed 0, test trials): the left bias -13.6 -> -3.6 mm
    with the SD 11.4 -> 12.0 mm is a smaller RMS error, not a change to explain; the right
    bias -7.1 -> +15.3 mm is."""
    from calib.commands.demo import _grew

    table = pd.DataFrame(
        [
            ("none", "left", -13.6, 11.4),
            ("mocap", "left", -3.6, 12.0),
            ("none", "right", -7.1, 34.2),
            ("mocap", "right", 15.3, 31.4),
        ],
        columns=["calibration", "side", "eps_mean_mm", "eps_sd_mm"],
    )
    assert not _grew(table, "mocap", "left")
    assert _grew(table, "mocap", "right")
