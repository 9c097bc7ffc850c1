"""``gaitcal inspect`` and ``gaitcal convert``, and how every command reads a study."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from calib.cli import main
from pipeline.io import read_imu
from tests.conftest import run_without_jax, shared_file

NGIMU = "xio-gait-tracking/short_walk.csv"
XIMU = "ximu-gait-tracking/straightLine_CalInertialAndMag.csv"


def _json(capsys, argv) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_inspect_ngimu_json_reports_rate_duplicates_gaps(capsys):
    path = shared_file(NGIMU)
    info = _json(capsys, ["inspect", str(path), "--fs", "400", "--json"])
    rec = read_imu(path, fs_nominal_hz=400)
    assert info["format"] == "ngimu"
    assert info["units"] == {"acc": "g", "gyr": "deg_s", "source": "column headers"}
    assert info["gravity"]["verdict"] == "ok"
    assert info["n_rows"] == rec.report.n_rows and info["n_samples"] == rec.n_samples
    assert info["duplicates_removed"] == rec.report.n_duplicates_removed > 0
    gaps = [n for _, n in rec.report.gaps]
    assert info["gaps"] == {"count": len(gaps), "longest": max(gaps), "total_missing": sum(gaps)}
    rate = info["rate_from_time_stamps"]
    assert rate["off_nominal_pct"] == pytest.approx(100 * (rate["fs_hz"] / 400 - 1))
    assert rate["off_nominal_pct"] < 0  # the NGIMU runs slow: median step 2.5105 ms
    assert rate["median_dt_s"] == pytest.approx(np.median(np.diff(rec.time_s[rec.rows() >= 0])))
    assert info["duration_s"] == pytest.approx(rec.time_s[-1] - rec.time_s[0])


def test_inspect_text_lists_every_item(capsys):
    path = shared_file(NGIMU)
    assert main(["inspect", str(path), "--fs", "400"]) == 0
    out = capsys.readouterr().out
    for label in (
        "format:",
        "units:",
        "gravity:",
        "rows:",
        "duration:",
        "rate:",
        "median dt:",
        "duplicates:",
        "gaps:",
    ):
        assert label in out
    assert "Hz from time stamps" in out and "off nominal" in out


def test_inspect_ximu_reports_packet_counter(capsys):
    path = shared_file(XIMU)
    info = _json(capsys, ["inspect", str(path), "--json"])
    assert info["format"] == "ximu"
    assert info["rate_from_time_stamps"] is None and info["duration_s"] is None
    assert info["gaps"]["count"] == 0
    assert len(info["packet_counter"]) == 1 and "0 flips" in info["packet_counter"][0]
    assert main(["inspect", str(path), "--fs", "256"]) == 0
    out = capsys.readouterr().out
    assert "counter:" in out and "nominal rate" in out


def test_inspect_gaitmap_needs_no_option_and_refuses_g(capsys, tmp_path):
    path = shared_file("gaitmap-healthy/imu_sample_ic_stride.csv")
    info = _json(capsys, ["inspect", str(path), "--side", "right", "--json"])
    assert info["format"] == "gaitmap" and info["gravity"]["verdict"] == "ok"
    assert any("right_sensor" in n for n in info["notes"])
    in_g = tmp_path / "in_g.csv"
    rows = [",index,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z"]
    rows += [f"{i},{i},0.01,-0.02,1.0,0.5,0.1,-0.2" for i in range(300)]
    in_g.write_text("\n".join(rows) + "\n")
    assert main(["inspect", str(in_g)]) == 2
    err = capsys.readouterr().err
    assert "--acc-unit g" in err and err.count("\n") == 1
    info = _json(capsys, ["inspect", str(in_g), "--acc-unit", "g", "--json"])
    assert info["units"]["acc"] == "g" and info["gravity"]["verdict"] == "ok"


def test_convert_writes_repaired_canonical_atomically(tmp_path, capsys):
    src = shared_file(NGIMU)
    out = tmp_path / "walk.csv"
    assert main(["convert", str(src), "--out", str(out), "--fs", "400"]) == 0
    assert "wrote" in capsys.readouterr().out
    back = read_imu(out)
    ref = read_imu(src)
    np.testing.assert_array_equal(back.acc_m_s2, ref.acc_m_s2)
    np.testing.assert_array_equal(back.gyr_rad_s, ref.gyr_rad_s)
    np.testing.assert_array_equal(back.time_s, ref.time_s)
    assert back.report.gaps == () and back.report.n_duplicates_removed == 0
    before = out.read_bytes()
    # an existing output is refused without --force, and left as it was
    assert main(["convert", str(src), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "output exists" in err and "--force" in err and err.count("\n") == 1
    assert out.read_bytes() == before
    assert main(["convert", str(src), "--out", str(out), "--force", "--acc-unit-out", "g"]) == 0
    assert out.read_text().splitlines()[0].startswith("time_s,acc_x_g,")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.csv"]


def test_convert_ximu_without_time_stamps(tmp_path, capsys):
    src = shared_file(XIMU)
    out = tmp_path / "x.csv"
    assert main(["convert", str(src), "--out", str(out)]) == 0
    assert "no time stamps" in capsys.readouterr().out
    assert (
        out.read_text().splitlines()[0]
        == "acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s"
    )
    np.testing.assert_array_equal(read_imu(out).acc_m_s2, read_imu(src).acc_m_s2)


def test_convert_refuses_its_input_as_output(tmp_path, capsys):
    path = tmp_path / "c.csv"
    path.write_text("acc_x_g,acc_y_g,acc_z_g,gyr_x_deg_s,gyr_y_deg_s,gyr_z_deg_s\n0,0,1,0,0,0\n")
    assert main(["convert", str(path), "--out", str(path), "--force"]) == 2
    assert "names the input file" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["inspect", "convert"])
def test_bad_file_exits_2_with_one_line(tmp_path, capsys, command):
    path = tmp_path / "bad.csv"
    path.write_text("time_s,acc_x_g\n0,1\n")
    argv = [command, str(path)] + (
        ["--out", str(tmp_path / "o.csv")] if command == "convert" else []
    )
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"gaitcal {command}: error: '{path}'") and err.count("\n") == 1
    assert not (tmp_path / "o.csv").exists()


def test_console_script_on_garbage_exits_2_without_traceback(tmp_path):
    garbage = tmp_path / "garbage.csv"
    garbage.write_bytes(np.random.default_rng(0).bytes(2000))
    exe = Path(sys.executable).with_name("gaitcal")
    res = subprocess.run([str(exe), "inspect", str(garbage)], capture_output=True, text=True)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert res.stderr.startswith("gaitcal inspect: error: ") and res.stderr.count("\n") == 1


def test_inspect_and_convert_run_without_jax(tmp_path):
    src = tmp_path / "c.csv"
    src.write_text(
        "acc_x_g,acc_y_g,acc_z_g,gyr_x_deg_s,gyr_y_deg_s,gyr_z_deg_s\n" + "0,0,1,0,0,0\n" * 30
    )
    code = textwrap.dedent(
        f"""
        import sys
        from calib.cli import main
        assert main(['inspect', {str(src)!r}, '--json']) == 0
        assert main(['convert', {str(src)!r}, '--out', {str(tmp_path / "o.csv")!r}]) == 0
        assert not any(k.split('.')[0] == 'jax' for k in sys.modules)
        """
    )
    res = run_without_jax(code)
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize(
    "command, extra",
    [
        ("process", ["--out", "{o}/s.csv"]),
        ("calibrate", ["--objective", "endpoint", "--out", "{o}/c.json"]),
        ("evaluate", ["--out", "{o}/ev"]),
    ],
)
def test_commands_read_a_study_one_way(tmp_path, capsys, command, extra):
    """Every command reads its study with pipeline.io.read_study: the same refusals with
    the same messages (a missing file; --device with a manifest, which calibrate used to
    ignore), exit 2, nothing written."""
    missing = tmp_path / "none.csv"
    argv = [command, str(missing)] + [a.format(o=tmp_path) for a in extra]
    assert main(argv) == 2
    assert capsys.readouterr().err == f"gaitcal {command}: error: '{missing}': no such file\n"
    if command == "evaluate":
        return
    manifest = tmp_path / "m.csv"
    manifest.write_text("subject,trial,side,imu_path,fs_nominal_hz\n", encoding="utf-8")
    argv = [command, str(manifest), "--device", "BR7"] + [a.format(o=tmp_path) for a in extra]
    assert main(argv) == 2
    assert capsys.readouterr().err == (
        f"gaitcal {command}: error: '{manifest}': --device names the device of a single"
        " recording; a manifest names each leg's device in its device column\n"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.csv"]
