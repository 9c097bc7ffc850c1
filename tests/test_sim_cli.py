"""``gaitcal simulate`` and the simulator's files: round trip, determinism, bad input."""

from __future__ import annotations

import hashlib
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import run_without_jax

from calib.cli import main
from pipeline.io import read_manifest
from pipeline.sim import read_truth, simulate_study, write_sim_study


def _digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def paper_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "out"
    assert main(["simulate", "--preset", "paper", "--seed", "0", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def paper_sim():
    return simulate_study("paper", seed=0)


def test_cli_prints_what_it_wrote(tmp_path, capsys):
    out = tmp_path / "o"
    assert (
        main(["simulate", "--preset", "paper", "--seed", "3", "--trials", "1", "--out", str(out)])
        == 0
    )
    text = capsys.readouterr().out
    for word in (
        "H01",
        "S01",
        "BR01-L",
        "BR01-R",
        "strides in the capture volume",
        "fs_effective",
        "manifest.csv",
    ):
        assert word in text


def test_manifest_reads_back_the_same_arrays(paper_dir, paper_sim):
    study = read_manifest(paper_dir / "manifest.csv")
    assert [(t.subject, t.trial) for t in study.trials] == [
        (t.subject, t.trial) for t in paper_sim.study.trials
    ]
    for got, want in zip(study.trials, paper_sim.study.trials, strict=True):
        assert (got.group, got.paretic_side, got.walkway_length_m, got.loop) == (
            want.group,
            want.paretic_side,
            want.walkway_length_m,
            want.loop,
        )
        for side in ("left", "right"):
            g, w = got.leg(side), want.leg(side)
            np.testing.assert_array_equal(g.acc_m_s2, w.acc_m_s2)
            np.testing.assert_array_equal(g.gyr_rad_s, w.gyr_rad_s)
            assert g.fs_nominal_hz == 256.0 and g.device == w.device
            assert got.mocap_links[side].markers == want.mocap_links[side].markers
            assert got.mocap_links[side].offset_s == want.mocap_links[side].offset_s
        assert got.mocap.marker_names == want.mocap.marker_names
        assert got.mocap.fs_hz == want.mocap.fs_hz == 100.0
        # written in mm at full precision: equal to rounding of the unit change
        np.testing.assert_allclose(
            got.mocap.positions_m, want.mocap.positions_m, rtol=0, atol=1e-12, equal_nan=True
        )


def test_same_seed_writes_byte_identical_files(paper_dir, tmp_path):
    again = tmp_path / "again"
    assert main(["simulate", "--preset", "paper", "--seed", "0", "--out", str(again)]) == 0
    assert _digest(again) == _digest(paper_dir)


def test_other_seed_writes_other_files(paper_dir, tmp_path):
    other = tmp_path / "other"
    assert (
        main(["simulate", "--preset", "paper", "--seed", "1", "--trials", "1", "--out", str(other)])
        == 0
    )
    a = (paper_dir / "imu" / "H01_T01_left.csv").read_bytes()
    b = (other / "imu" / "H01_T01_left.csv").read_bytes()
    assert a != b


def test_truth_file_reads_back(paper_dir, paper_sim):
    truth = read_truth(paper_dir / "truth.json")
    mem = paper_sim.truth
    assert truth.seed == 0 and truth.preset == "paper"
    assert truth.subjects == mem.subjects
    assert {k: v.to_dict() for k, v in truth.devices.items()} == {
        k: v.to_dict() for k, v in mem.devices.items()
    }
    for a, b in zip(truth.trials, mem.trials, strict=True):
        assert a.mocap_offset_s == b.mocap_offset_s
        for side in ("left", "right"):
            la, lb = a.legs[side], b.legs[side]
            for name in (
                "ic_time_s",
                "ic_sample",
                "ic_row",
                "to_time_s",
                "stride_length_m",
                "stride_length_horizontal_m",
                "stride_in_capture",
                "row_sample_index",
            ):
                np.testing.assert_array_equal(getattr(la, name), getattr(lb, name))
            assert la.device.to_dict() == lb.device.to_dict()
    with pytest.raises(ValueError, match="read from a file"):
        truth.trials[0].legs["left"].state()


def test_truth_contacts_are_rows_of_the_written_file(paper_dir):
    truth = read_truth(paper_dir)
    study = read_manifest(paper_dir / "manifest.csv")
    for t, tr in zip(study.trials, truth.trials, strict=True):
        for side in ("left", "right"):
            leg, lt = t.leg(side), tr.legs[side]
            assert lt.n_samples == leg.n_samples
            assert (lt.ic_row >= 0).all() and (lt.ic_row < leg.n_samples).all()
            # the row nearest in true time
            np.testing.assert_array_equal(lt.ic_row, np.rint(lt.ic_sample).astype(int))


def test_paper_preset_refuses_subjects_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "x"
    assert (
        main(["simulate", "--preset", "paper", "--subjects", "3", "--seed", "0", "--out", str(out)])
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert "--subjects" in err and "\n" not in err and "Traceback" not in err
    assert not out.exists()


def test_non_empty_output_is_refused_without_force(tmp_path, capsys):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    args = ["simulate", "--preset", "paper", "--trials", "1", "--seed", "0", "--out", str(out)]
    assert main(args) == 2
    assert "not empty" in capsys.readouterr().err
    assert main(args + ["--force"]) == 0
    assert (out / "keep.txt").read_text() == "x"
    assert (out / "manifest.csv").exists()


@pytest.mark.parametrize("fmt", ["tsv", "c3d"])
def test_cohort_with_other_mocap_formats(tmp_path, fmt):
    out = tmp_path / fmt
    args = [
        "simulate",
        "--preset",
        "cohort",
        "--subjects",
        "2",
        "--trials",
        "1",
        "--mount",
        "foot",
        "--floor",
        "soft",
        "--mocap-format",
        fmt,
        "--seed",
        "5",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    study = read_manifest(out / "manifest.csv")
    assert len(study.trials) == 2
    devices = {leg.device for t in study.trials for leg in t.legs}
    assert devices == {"BR001-L", "BR001-R", "BR002-L", "BR002-R"}
    sim = simulate_study("cohort", seed=5, n_subjects=2, n_trials=1, mount="foot", floor="soft")
    for got, want in zip(study.trials, sim.study.trials, strict=True):
        np.testing.assert_array_equal(got.left.acc_m_s2, want.left.acc_m_s2)
        # QTM TSV and C3D store millimetres with limited precision (C3D as float32)
        tol = 1e-6 if fmt == "tsv" else 2e-5
        np.testing.assert_allclose(
            got.mocap.positions_m, want.mocap.positions_m, rtol=0, atol=tol, equal_nan=True
        )


def test_stream_defects_survive_the_files(tmp_path):
    sim = simulate_study("paper", seed=2, n_trials=1, timestamps=True, stream_defects=True)
    manifest = write_sim_study(sim, tmp_path / "d")
    study = read_manifest(manifest)
    n_dup = 0
    for got, st in zip(study.trials, sim.trials, strict=True):
        for side in ("left", "right"):
            raw, leg = st.raw[side], got.leg(side)
            n_dup += raw.n_duplicated
            rows = leg.rows()
            kept = rows >= 0  # the reader may fill gaps; compare the rows it read
            np.testing.assert_array_equal(leg.acc_m_s2[kept], raw.acc_m_s2[rows[kept]])
            np.testing.assert_array_equal(leg.time_s[kept], raw.time_s[rows[kept]])
    assert n_dup > 0


def test_simulate_never_imports_jax(tmp_path):
    code = textwrap.dedent(
        f"""
        import sys
        from calib.cli import main
        rc = main(['simulate', '--preset', 'paper', '--trials', '1', '--seed', '0', '--out', {str(tmp_path / "nj")!r}])
        assert rc == 0, rc
        assert not any(m.split('.')[0] == 'jax' for m in sys.modules)
        """
    )
    res = run_without_jax(code, timeout=120)
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize("scale", ["-1", "nan"])
def test_negative_heel_strike_scale_exits_2_with_the_option(tmp_path, capsys, scale):
    """Refused by the command with the option's name (it was a bare ValueError of the
    simulator's TrialConfig, exit 1 with a traceback)."""
    out = tmp_path / "x"
    args = ["simulate", "--heel-strike-scale", scale, "--seed", "0", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err == f"gaitcal simulate: error: --heel-strike-scale must be >= 0, got {float(scale)}\n"
    assert not out.exists()


@pytest.mark.parametrize(
    ("option", "value", "says"),
    [
        (
            "--sensor-height",
            "-0.1",
            "sensor_height_m = -0.1 m is outside its physical range 0.08 to 0.42 m",
        ),
        (
            "--sensor-height",
            "0.9",
            "sensor_height_m = 0.9 m is outside its physical range 0.08 to 0.42 m",
        ),
        (
            "--cadence",
            "300",
            "cadence_steps_min = 300 steps/min is outside its physical range 40 to 160",
        ),
        (
            "--cadence",
            "5",
            "cadence_steps_min = 5 steps/min is outside its physical range 40 to 160",
        ),
        ("--heel-strike-scale", "9", "heel_strike_scale = 9 is outside its physical range 0 to 4"),
    ],
)
def test_option_outside_its_physical_range_exits_2_naming_value_and_range(
    tmp_path, capsys, option, value, says
):
    out = tmp_path / "x"
    assert main(["simulate", option, value, "--seed", "0", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1
    assert not out.exists()


def test_gait_and_body_values_outside_their_range_are_input_errors():
    from pipeline.errors import InputError
    from pipeline.sim import BodyGeometry, GaitParams, SubjectParams

    with pytest.raises(InputError, match=r"shank_sensor_height_m = -0.2 m .* 0.05 to 0.45 m"):
        BodyGeometry(shank_sensor_height_m=-0.2)
    with pytest.raises(InputError, match=r"stride_time_s = 0.3 s .* 0.6 to 3 s"):
        SubjectParams(subject="X", stride_time_s=0.3)
    with pytest.raises(InputError, match=r"stance_roll_deg = 40 deg .* 0 to 15 deg"):
        GaitParams(stance_roll_deg=40.0)


def test_sensor_height_and_cadence_options_reach_every_wearer():
    from pipeline.sim import simulate_study

    sim = simulate_study("paper", seed=0, n_trials=1, sensor_height_m=0.2, cadence_steps_min=100.0)
    for s in sim.truth.subjects.values():
        assert s.geometry.shank_sensor_height_m == 0.2
        assert s.stride_time_s == pytest.approx(1.2)
    for t in sim.truth.trials:
        assert np.median(t.legs["left"].stride_time_s) == pytest.approx(1.2, rel=0.05)
