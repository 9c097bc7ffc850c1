"""The study manifest: reading a study back, its errors, and the mocap links.

The mocap reader belongs to pipeline.io.mocap; the tests of how the manifest uses it
(read once per file, rate agreement) put a stand-in for it in sys.modules, so they check
the manifest's logic and not the mocap readers."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.io import (
    MANIFEST_COLUMNS,
    is_manifest,
    read_manifest,
    read_study,
    write_canonical_imu,
    write_manifest,
)
from pipeline.types import LegRecording, MocapRecording
from tests.conftest import shared_file


def _leg(rng, n=300, fs=256.0) -> LegRecording:
    return LegRecording(
        acc_m_s2=rng.normal(size=(n, 3)) + [0, 0, 9.81],
        gyr_rad_s=rng.normal(size=(n, 3)),
        fs_nominal_hz=fs,
        time_s=np.arange(n) / fs,
    )


@pytest.fixture
def study_dir(tmp_path, rng):
    """Two subjects, two trials each, both legs, canonical files in a sub-folder."""
    (tmp_path / "imu").mkdir()
    rows, legs = [], {}
    for subject, group, paretic in (("S01", "healthy", "none"), ("S02", "stroke", "right")):
        for trial in ("t1", "t2"):
            for side in ("left", "right"):
                rec = _leg(rng)
                name = f"imu/{subject}_{trial}_{side}.csv"
                write_canonical_imu(rec, tmp_path / name)
                legs[(subject, trial, side)] = rec
                rows.append(
                    {
                        "subject": subject,
                        "trial": trial,
                        "side": side,
                        "imu_path": name,
                        "fs_nominal_hz": 256.0,
                        "device": f"{subject}-{side}",
                        "group": group,
                        "paretic_side": paretic,
                        "walkway_length_m": 8.0,
                        "loop": trial == "t2",
                    }
                )
    write_manifest(rows, tmp_path / "manifest.csv")
    return tmp_path, rows, legs


def test_manifest_round_trip_gives_back_the_arrays(study_dir):
    root, rows, legs = study_dir
    study = read_manifest(root / "manifest.csv")
    assert study.subjects == ("S01", "S02")
    assert len(study.trials) == 4
    for trial in study.trials:
        assert trial.walkway_length_m == 8.0
        assert trial.loop is (trial.trial == "t2")
        assert trial.group == ("healthy" if trial.subject == "S01" else "stroke")
        assert trial.paretic_side == ("none" if trial.subject == "S01" else "right")
        assert trial.mocap is None and dict(trial.mocap_links) == {}
        for side in ("left", "right"):
            leg = trial.leg(side)
            ref = legs[(trial.subject, trial.trial, side)]
            np.testing.assert_array_equal(leg.acc_m_s2, ref.acc_m_s2)
            np.testing.assert_array_equal(leg.gyr_rad_s, ref.gyr_rad_s)
            np.testing.assert_array_equal(leg.time_s, ref.time_s)
            assert leg.side == side and leg.subject == trial.subject and leg.trial == trial.trial
            assert leg.device == f"{trial.subject}-{side}" and leg.fs_nominal_hz == 256.0


def test_manifest_without_loading(study_dir):
    root, _, _ = study_dir
    study = read_manifest(root / "manifest.csv", load=False)
    leg = study.trials[0].left
    assert leg.n_samples == 0
    assert leg.source.endswith("imu/S01_t1_left.csv")
    assert leg.device == "S01-left" and leg.fs_nominal_hz == 256.0


def test_write_manifest_refuses_existing_and_unknown_columns(study_dir):
    root, rows, _ = study_dir
    with pytest.raises(InputError, match="output exists"):
        write_manifest(rows, root / "manifest.csv")
    with pytest.raises(InputError, match="unknown column 'imu_fromat'"):
        write_manifest([{**rows[0], "imu_fromat": "canonical"}], root / "other.csv")
    with pytest.raises(InputError, match="has no 'fs_nominal_hz'"):
        write_manifest(
            [{k: v for k, v in rows[0].items() if k != "fs_nominal_hz"}], root / "other.csv"
        )
    header = (root / "manifest.csv").read_text().splitlines()[0].split(",")
    assert header == [c for c in MANIFEST_COLUMNS if c in rows[0]]


def test_absolute_path_and_real_two_sensor_file(tmp_path):
    path = shared_file("gaitmap-healthy/imu_sample_ic_stride.csv")
    rows = [
        {
            "subject": "H1",
            "trial": "4x10",
            "side": s,
            "imu_path": path,
            "fs_nominal_hz": 102.4,
            "imu_format": "gaitmap",
        }
        for s in ("left", "right")
    ]
    write_manifest(rows, tmp_path / "m.csv")
    trial = read_manifest(tmp_path / "m.csv").trials[0]
    assert trial.left.n_samples == trial.right.n_samples == 4053
    assert not np.array_equal(trial.left.acc_m_s2, trial.right.acc_m_s2)
    assert any("left_sensor" in n for n in trial.left.report.notes)
    assert any("right_sensor" in n for n in trial.right.report.notes)


HEADER = "subject,trial,side,imu_path,fs_nominal_hz"


def _manifest(root, text: str):
    path = root / "manifest.csv"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    "body, pattern",
    [
        (
            "subject,trial,side,imu_path\nS,t,left,imu/S01_t1_left.csv\n",
            r"line 1, column 'fs_nominal_hz': required column missing",
        ),
        (
            HEADER + ",colour\nS,t,left,imu/S01_t1_left.csv,256,red\n",
            r"line 1, column 'colour': unknown manifest column",
        ),
        (
            HEADER + "\nS,t,middle,imu/S01_t1_left.csv,256\n",
            r"line 2, column 'side': unknown side 'middle'",
        ),
        (
            HEADER + "\nS,t,left,imu/nope.csv,256\n",
            r"line 2, column 'imu_path': no file 'imu/nope.csv' \(looked for '.*imu/nope.csv'\)",
        ),
        (
            HEADER + "\nS,t,left,imu/S01_t1_left.csv,fast\n",
            r"line 2, column 'fs_nominal_hz': 'fast' is not a number",
        ),
        (
            HEADER + "\nS,t,left,imu/S01_t1_left.csv,-256\n",
            r"line 2, column 'fs_nominal_hz': '-256' is not a positive number",
        ),
        (
            HEADER + "\nS,t,left,imu/S01_t1_left.csv,256\n\nS,t,left,imu/S01_t1_right.csv,256\n",
            r"line 4, column 'side': the left leg of S/t is listed twice \(also line 2\)",
        ),
        (
            HEADER + ",loop\nS,t,left,imu/S01_t1_left.csv,256,maybe\n",
            r"line 2, column 'loop': 'maybe' is not true or false",
        ),
        (
            HEADER
            + ",group\nS,t,left,imu/S01_t1_left.csv,256,a\nS,t,right,imu/S01_t1_right.csv,256,b\n",
            r"line 3, column 'group': 'b' disagrees with line 2",
        ),
        (
            HEADER + ",imu_format\nS,t,left,imu/S01_t1_left.csv,256,xls\n",
            r"column 'imu_format': unknown format 'xls'",
        ),
        (HEADER + "\nS,t,left,imu/S01_t1_left.csv\n", r"line 2: has 4 cells but the header has 5"),
        (
            HEADER + ",mocap_markers\nS,t,left,imu/S01_t1_left.csv,256,A B\n",
            r"column 'mocap_markers': markers given but no mocap_path",
        ),
        (HEADER + "\n", r"has a header but no rows"),
        ("", r"file is empty"),
    ],
)
def test_manifest_errors_name_line_and_column(study_dir, body, pattern):
    root, _, _ = study_dir
    path = _manifest(root, body)
    with pytest.raises(InputError, match=pattern) as info:
        read_manifest(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_manifest_prefixes_recording_errors_with_its_line(study_dir):
    root, _, _ = study_dir
    (root / "imu" / "broken.csv").write_text("time_s,acc_x_g\n0,1\n")
    path = _manifest(root, HEADER + "\nS,t,left,imu/broken.csv,256\n")
    with pytest.raises(
        InputError,
        match=r"manifest.csv', line 2, column 'imu_path': '.*broken.csv', line 1, column 'acc_y_g",
    ):
        read_manifest(path)


# --------------------------------------------------------------------------- mocap links


@pytest.fixture
def fake_mocap(monkeypatch):
    """A stand-in pipeline.io.mocap whose files state 100 Hz in their header."""
    calls = []

    def read_mocap(path, *, fmt=None, fs_hz=None, up="z"):
        calls.append((str(path), fs_hz, up))
        n = 50
        pos = np.zeros((n, 4, 3))
        return MocapRecording(
            positions_m=pos, marker_names=("A", "B", "C", "D"), fs_hz=100.0, up=up, source=str(path)
        )

    module = types.ModuleType("pipeline.io.mocap")
    module.read_mocap = read_mocap
    module.__all__ = ["read_mocap"]
    monkeypatch.setitem(sys.modules, "pipeline.io.mocap", module)
    return calls


MOCAP_HEADER = HEADER + ",mocap_path,mocap_fs_hz,mocap_markers,mocap_offset_s,mocap_up"


def test_shared_mocap_file_is_read_once_and_linked_per_side(study_dir, fake_mocap):
    root, _, _ = study_dir
    (root / "mocap.csv").write_text("stand-in\n")
    path = _manifest(
        root,
        MOCAP_HEADER
        + "\nS,t,left,imu/S01_t1_left.csv,256,mocap.csv,100,A B,1.5,y"
        + "\nS,t,right,imu/S01_t1_right.csv,256,mocap.csv,100,C D,1.5,y\n",
    )
    trial = read_manifest(path).trials[0]
    assert len(fake_mocap) == 1
    assert fake_mocap[0][1:] == (100.0, "y")
    assert trial.mocap is not None and trial.mocap.up == "y"
    assert trial.mocap_links["left"].markers == ("A", "B")
    assert trial.mocap_links["right"].markers == ("C", "D")
    assert trial.mocap_links["left"].offset_s == 1.5


def test_mocap_rate_disagreeing_with_file_header_refuses_the_row(study_dir, fake_mocap):
    root, _, _ = study_dir
    (root / "mocap.csv").write_text("stand-in\n")
    path = _manifest(
        root, MOCAP_HEADER + "\nS,t,left,imu/S01_t1_left.csv,256,mocap.csv,120,A,0,z\n"
    )
    with pytest.raises(
        InputError,
        match=r"line 2, column 'mocap_fs_hz': 120 Hz disagrees with the rate in '.*mocap.csv' \(100 Hz\)",
    ):
        read_manifest(path)


def test_unknown_marker_and_two_mocap_files_are_refused(study_dir, fake_mocap):
    root, _, _ = study_dir
    for name in ("m1.csv", "m2.csv"):
        (root / name).write_text("stand-in\n")
    path = _manifest(root, MOCAP_HEADER + "\nS,t,left,imu/S01_t1_left.csv,256,m1.csv,,Z,0,z\n")
    with pytest.raises(InputError, match=r"line 2: .*no marker 'Z'"):
        read_manifest(path)
    path = _manifest(
        root,
        MOCAP_HEADER
        + "\nS,t,left,imu/S01_t1_left.csv,256,m1.csv,,A,0,z"
        + "\nS,t,right,imu/S01_t1_right.csv,256,m2.csv,,B,0,z\n",
    )
    with pytest.raises(
        InputError, match=r"line 3, column 'mocap_path': trial S/t names two mocap files"
    ):
        read_manifest(path)


def test_legs_recorded_apart_are_marked_not_synchronised(tmp_path):
    rows = [
        {
            "subject": "MS1",
            "trial": "walk",
            "side": side,
            "imu_path": shared_file(f"gaitmap-ms/imu_sample_ms_{side}.csv"),
            "fs_nominal_hz": 102.4,
            "synchronised": False,
        }
        for side in ("left", "right")
    ]
    write_manifest(rows, tmp_path / "ms.csv")
    trial = read_manifest(tmp_path / "ms.csv").trials[0]
    assert trial.synchronised is False
    assert trial.left.n_samples == trial.right.n_samples == 7000
    write_manifest(
        [{k: v for k, v in r.items() if k != "synchronised"} for r in rows],
        tmp_path / "default.csv",
    )
    assert read_manifest(tmp_path / "default.csv").trials[0].synchronised is True


def test_real_qtm_file_through_the_manifest(tmp_path):
    pytest.importorskip(
        "pipeline.io.mocap", reason="the mocap readers (pipeline.io.mocap) are not in this checkout"
    )
    tsv = shared_file("qualisys-tsv/Measurement1.tsv")
    imu = tmp_path / "imu.csv"
    write_canonical_imu(_leg(np.random.default_rng(1)), imu)
    rows = [
        {
            "subject": "Q",
            "trial": "1",
            "side": side,
            "imu_path": "imu.csv" if side == "left" else imu,
            "fs_nominal_hz": 256,
            "mocap_path": tsv,
            "mocap_fs_hz": 100,
            "mocap_markers": markers,
        }
        for side, markers in (("left", ["New 0000", "New 0002"]), ("right", ["New 0003"]))
    ]
    write_manifest(rows, tmp_path / "m.csv")
    assert "'New 0000' 'New 0002'" in (tmp_path / "m.csv").read_text()
    trial = read_manifest(tmp_path / "m.csv").trials[0]
    assert trial.mocap.fs_hz == 100.0 and trial.mocap.n_frames == 2000
    assert trial.mocap_links["left"].markers == ("New 0000", "New 0002")
    rows[0]["mocap_fs_hz"] = rows[1]["mocap_fs_hz"] = 120
    write_manifest(rows, tmp_path / "m.csv", force=True)
    with pytest.raises(InputError, match=r"m.csv', line 2, .*100(\.0)? Hz"):
        read_manifest(tmp_path / "m.csv")


def test_read_study_of_a_manifest_is_read_manifest(study_dir):
    root, _, _ = study_dir
    a, b = read_study(root / "manifest.csv"), read_manifest(root / "manifest.csv")
    assert a.manifest == b.manifest
    assert [(t.subject, t.trial, t.loop, t.group) for t in a.trials] == [
        (t.subject, t.trial, t.loop, t.group) for t in b.trials
    ]
    for ta, tb in zip(a.trials, b.trials, strict=True):
        for la, lb in zip(ta.legs, tb.legs, strict=True):
            assert (la.side, la.device, la.fs_nominal_hz) == (lb.side, lb.device, lb.fs_nominal_hz)
            np.testing.assert_array_equal(la.acc_m_s2, lb.acc_m_s2)


def test_read_study_of_one_recording_is_a_one_leg_trial(study_dir):
    root, _, legs = study_dir
    path = root / "imu" / "S01_t1_left.csv"
    study = read_study(path, side="right", fs_nominal_hz=200.0, loop=True)
    assert study.manifest is None and len(study.trials) == 1
    (trial,) = study.trials
    assert (trial.subject, trial.trial, trial.loop) == ("S01_t1_left", "1", True)
    assert trial.left is None
    rec = trial.right
    assert (rec.side, rec.device, rec.fs_nominal_hz) == ("right", "S01_t1_left", 200.0)
    np.testing.assert_array_equal(rec.acc_m_s2, legs[("S01", "t1", "left")].acc_m_s2)
    # defaults: left, no nominal rate, no loop; --device and --format as given
    rec = read_study(path, device="BR7", fmt="canonical").trials[0].left
    assert (rec.device, rec.fs_nominal_hz) == ("BR7", None)
    assert read_study(path).trials[0].loop is False


def test_read_study_refusals(study_dir):
    root, _, _ = study_dir
    with pytest.raises(InputError) as exc:
        read_study(root / "absent.csv")
    assert str(exc.value) == f"'{root / 'absent.csv'}': no such file"
    with pytest.raises(InputError) as exc:
        read_study(root / "manifest.csv", device="BR7")
    assert str(exc.value) == (
        f"'{root / 'manifest.csv'}': --device names the device of a single recording; a"
        " manifest names each leg's device in its device column"
    )
    assert is_manifest(root / "manifest.csv") and not is_manifest(root / "imu" / "S01_t1_left.csv")
    assert not is_manifest(root / "absent.csv")
