"""Calibrating on loop walks in a small Vicon room (issue 18's pyshoe-vicon half/half figure).

Most strides of the pyshoe-vicon walks turn by more than 30 degrees (flag ``turn``):
``calibrate --include-turns`` fits on the strides that ``evaluate --include-turns`` scores,
a walk with no untagged stride under the defaults does not make ``calibrate`` refuse its
file, and ``experiments/pyshoe_holdout.py`` calibrates on one part of the walks and scores
another. Real recordings in ``../shared/data``; skipped where they are absent.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import device_calibration, experiment, shared_file


def _walks(tmp_path, rows: slice):
    """The manifest's walks ``rows`` as a foot-mounted study (as the script builds it)."""
    from pipeline.io import read_study

    manifest = shared_file("pyshoe-vicon/manifest.csv")
    script = experiment("pyshoe_holdout")
    path = script._half_manifest(
        pd.read_csv(manifest).iloc[rows], manifest.parent, tmp_path / "walks.csv"
    )
    return read_study(path)


def test_calibrate_fits_the_strides_evaluate_scores_with_and_without_turns(tmp_path):
    """The mocap objective's strides are evaluate's included strides, with the same
    reference lengths, both by default and with turns counted (walks 1-2: 1 stride
    without turns, 18 with them, when this was written)."""
    pytest.importorskip("jax")
    from calib.calibrate import CalibrationSpec, initial_problem
    from pipeline.agreement import evaluate_study

    study = _walks(tmp_path, slice(0, 2))
    counted = {}
    for turns in (False, True):
        setup = initial_problem(study.trials, CalibrationSpec({"mocap": 1.0}, include_turns=turns))
        t = setup.problem.targets
        fit_ref = np.sort(np.asarray(t.ref_length_m)[np.asarray(t.ref_mask)])
        ev = evaluate_study(study, include_turns=turns)
        inc = ev.strides[ev.strides["included"].astype(bool)]
        ev_ref = np.sort(inc["ref_length_m"].to_numpy(float))
        assert fit_ref.size == ev_ref.size
        np.testing.assert_allclose(fit_ref, ev_ref, atol=1e-9)
        counted[turns] = fit_ref.size
    assert counted[True] >= 10 * max(counted[False], 1)  # turns are most strides here


def test_a_walk_without_untagged_strides_before_does_not_refuse_the_file(tmp_path):
    """Walk 2 has no stride without the flag ``turn`` under the defaults: a calibration is
    not to blame for that, so it is a note (saying what --include-turns would count),
    not a refusal; counting turns, the walk has strides and there is no note."""
    pytest.importorskip("jax")
    from calib.calibrate.export import check_applies
    from pipeline.mounts import MountSettings
    from pipeline.strides import length_trusted
    from pipeline.study import process_study

    study = _walks(tmp_path, slice(1, 2))
    cal = device_calibration("microstrain-gx5", "right", 200.0, 1.02)
    (run,) = process_study(study.trials, base=MountSettings())
    assert not length_trusted(run.legs["right"].result.strides.flags).any()  # the premise
    notes = check_applies(study.trials, cal, MountSettings(), tmp_path / "cal.json")
    assert len(notes) == 1 and "with or without the calibration" in notes[0]
    assert "--include-turns counts them" in notes[0]
    out = tmp_path / "cal.json"
    assert check_applies(study.trials, cal, MountSettings(), out, include_turns=True) == []
    assert not out.exists()


@pytest.mark.slow
def test_holdout_script_calibrates_on_one_walk_and_improves_another(tmp_path, capsys):
    """The script, one direction on one walk per half (fitted on walk 6, tested on walk
    1): a calibration comes out (counting turns), it is compared on the same strides as
    the defaults, and it lowers the held-out |mean| and RMS (measured when this was
    written: 15 strides, defaults -1.88 +- 1.09 %, calibrated +0.84 +- 1.11 %); the script
    prints its verdict on the issue's goal."""
    pytest.importorskip("jax")
    data = shared_file("pyshoe-vicon/manifest.csv").parent.parent
    script = experiment("pyshoe_holdout")
    argv = ["--data", str(data), "--out", str(tmp_path), "--walks", "1", "--fit-on", "B"]
    assert script.main(argv) == 0
    out = capsys.readouterr().out
    table = pd.read_csv(tmp_path / "pyshoe_holdout.csv")
    assert len(table) == 1
    row = table.iloc[0].to_dict()
    assert (row["fit"], row["test"], row["status"]) == ("B", "A", "ok")
    assert row["n_strides"] >= 10
    assert abs(row["mean_pct_calibrated"]) < abs(row["mean_pct_defaults"])
    assert row["rms_pct_calibrated"] < row["rms_pct_defaults"]
    assert bool(row["goal_met"]) == script.goal_met(row)
    verdict = "met" if row["goal_met"] else "NOT met"
    assert f"on every held-out half): {verdict}" in out
