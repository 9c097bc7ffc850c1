"""The calibration file: round trip, schema, physical checks, application to legs."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.calibration import (
    SCHEMA_ID,
    Calibration,
    FittedValue,
    calibration_from_dict,
    read_calibration,
    write_calibration,
)
from pipeline.errors import CalibrationError, InputError
from pipeline.params import LegParams


def _cal(fs=256.3, scale=0.97, thr=0.6):
    return Calibration(
        devices={
            "BR01-L": {
                "side": "left",
                "fs_effective_hz": FittedValue(fs, 0.01),
                "scale": FittedValue(1.0, None, "anchored: reference leg"),
            },
            "BR01-R": {
                "side": "right",
                "fs_effective_hz": FittedValue(fs - 1, 0.02),
                "scale": FittedValue(scale, 0.003),
            },
        },
        wearers={
            "S01": {
                "left": {"stationary_threshold_m_s2": FittedValue(thr, 0.02)},
                "right": {"stationary_threshold_m_s2": FittedValue(thr + 0.1, 0.03)},
            }
        },
        defaults={
            "left": {"stationary_threshold_m_s2": FittedValue(0.5, None, "mean of wearers")},
            "right": {"stationary_threshold_m_s2": FittedValue(0.55, None, "mean of wearers")},
        },
        provenance={
            "objectives": [{"name": "mocap", "weight": 1.0}],
            "software": "gaitcal test",
            "created": "2026-12-13T00:00:00Z",
        },
    )


@settings(max_examples=30, deadline=None)
@given(
    fs=st.floats(50, 2000),
    scale=st.floats(0.6, 1.5),
    thr=st.floats(0.01, 5.0),
)
def test_round_trip(tmp_path_factory, fs, scale, thr):
    path = tmp_path_factory.mktemp("cal") / "c.json"
    cal = _cal(fs, scale, thr)
    write_calibration(cal, path)
    back = read_calibration(path)
    assert back.to_json() == cal.to_json()


def test_apply_to_known_and_unknown_devices(tmp_path):
    cal = _cal()
    p, notes = cal.leg_params(subject="S01", side="right", device="BR01-R")
    assert p.fs_effective_hz == pytest.approx(255.3) and p.scale == 0.97
    assert p.stationary_threshold_m_s2 == pytest.approx(0.7) and notes == []
    # an unknown wearer gets the per-side default threshold
    p, _ = cal.leg_params(subject="S99", side="left", device="BR01-L")
    assert p.stationary_threshold_m_s2 == 0.5
    with pytest.raises(CalibrationError, match="--allow-other-devices"):
        cal.leg_params(subject="S01", side="left", device="OTHER")
    p, notes = cal.leg_params(subject="S01", side="left", device="OTHER", allow_other_devices=True)
    assert p.fs_effective_hz is None and p.scale == 1.0 and notes
    assert p.stationary_threshold_m_s2 == 0.6


def test_refusals(tmp_path):
    good = _cal().to_json()
    cases = {
        "schema": ({**good, "schema": "gaitcal.calibration/9"}, "unknown calibration schema"),
        "nonphysical": (
            json.loads(json.dumps(good).replace('"value": 0.97', '"value": 7.0')),
            "not physical",
        ),
        "se null without reason": (
            json.loads(json.dumps(good).replace('"se": 0.003', '"se": null')),
            "invalid at",
        ),
        "missing": ({k: v for k, v in good.items() if k != "devices"}, "invalid at"),
    }
    for name, (obj, msg) in cases.items():
        with pytest.raises(CalibrationError, match=msg):
            calibration_from_dict(obj, name)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(CalibrationError, match="line 1"):
        read_calibration(bad)
    with pytest.raises(CalibrationError, match="not found"):
        read_calibration(tmp_path / "missing.json")
    assert good["schema"] == SCHEMA_ID


def test_existing_output_needs_force(tmp_path):
    path = tmp_path / "c.json"
    write_calibration(_cal(), path)
    with pytest.raises(InputError, match="--force"):
        write_calibration(_cal(), path)
    write_calibration(_cal(fs=300.0), path, force=True)
    assert read_calibration(path).devices["BR01-L"]["fs_effective_hz"].value == 300.0


def test_never_writes_an_invalid_file(tmp_path):
    cal = _cal(scale=9.0)
    path = tmp_path / "c.json"
    with pytest.raises(CalibrationError):
        write_calibration(cal, path)
    assert not path.exists() and list(tmp_path.iterdir()) == []


def test_leg_params_defaults_are_the_seeds():
    p = LegParams()
    assert p.stationary_threshold_m_s2 == pytest.approx(0.05 * 9.80665)
    assert (p.hp_cutoff_hz, p.lp_cutoff_hz, p.kp_init, p.kp_stance) == (0.001, 5.0, 1.0, 0.5)
    with pytest.raises(InputError, match="scale"):
        LegParams(scale=-1.0)


def test_a_wearer_entry_with_some_values_takes_the_others_from_the_defaults():
    """A wearer side that holds only a pivot radius (fitted for both legs, one leg
    recorded) keeps the per-side default threshold, and the radius overrides the one in
    the provenance settings."""
    cal = _cal()
    cal.wearers["S02"] = {"right": {"pivot_radius_m": FittedValue(0.26, 0.004)}}
    cal.provenance["settings"] = {"zupt": "pivot", "pivot_radius_m": 0.28}
    p, _ = cal.leg_params(subject="S02", side="right", device="BR01-R")
    assert p.pivot_radius_m == 0.26 and p.stationary_threshold_m_s2 == 0.55
    p, _ = cal.leg_params(subject="S02", side="left", device="BR01-L")
    assert p.pivot_radius_m == 0.28 and p.stationary_threshold_m_s2 == 0.5
