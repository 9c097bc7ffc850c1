"""Faults and careless or hostile input: nothing silently wrong, nothing lost (issue 20).

Outputs (concurrent writers, --force, two outputs on one path, names from manifests,
formula cells), OS errors on output (read-only, full disk, a folder as a file). The
cases that need a small or read-only file system mount a tmpfs and skip, with the
reason, where the machine does not allow it.
"""

from __future__ import annotations

import contextlib
import errno
import json
import multiprocessing
import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from calib.cli import main
from pipeline._atomic import (
    atomic_path,
    check_distinct_names,
    neutralise_formulas,
    output_set,
    safe_name,
)
from pipeline.errors import OutputError

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def sim_study(tmp_path_factory) -> Path:
    """One simulated paper trial (two shank legs with mocap): its manifest."""
    out = tmp_path_factory.mktemp("sim")
    assert (
        main(
            [
                "simulate",
                "--preset",
                "paper",
                "--trials",
                "1",
                "--seed",
                "0",
                "--out",
                str(out),
                "--force",
            ]
        )
        == 0
    )
    return out / "manifest.csv"


def _one_leg_manifest(sim_manifest: Path, dest: Path, names: list[tuple[str, str]]) -> Path:
    """A manifest of the simulated study's first leg, once per ``(subject, trial)``."""
    rows = pd.read_csv(sim_manifest, dtype=str, keep_default_na=False)
    first = rows.iloc[[0]].copy()
    first["imu_path"] = str((sim_manifest.parent / first["imu_path"].iloc[0]).resolve())
    first["mocap_path"] = str((sim_manifest.parent / first["mocap_path"].iloc[0]).resolve())
    out = []
    for subject, trial in names:
        r = first.copy()
        r["subject"], r["trial"] = subject, trial
        out.append(r)
    path = dest / "manifest.csv"
    pd.concat(out).to_csv(path, index=False)
    return path


@contextlib.contextmanager
def _tmpfs(path: Path, options: str):
    """A tmpfs at ``path`` (``options`` as for mount -o), or skip."""
    path.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.decode().strip() or r.returncode})")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def _listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


# ----------------------------------------------------------------------------- atomic claims


def _writer(path_base: str, n_tries: int, who: int, barrier, results) -> None:
    from pipeline._atomic import atomic_path, check_writable
    from pipeline.errors import OutputError

    for i in range(n_tries):
        p = Path(f"{path_base}_{i}.txt")
        barrier.wait()
        try:
            check_writable(p, force=False)
            with atomic_path(p) as tmp:
                tmp.write_text(f"writer {who}\n" * 200, encoding="utf-8")
            results.put((i, who, "won"))
        except OutputError as exc:
            results.put((i, who, "refused" if "output exists" in str(exc) else f"other: {exc}"))


def test_concurrent_writers_leave_one_winner(tmp_path):
    """N processes claim one path at once, 100 times: one winner each time, N-1 clear
    refusals, and the file holds the winner's content whole."""
    n_proc, n_tries = 4, 100
    ctx = multiprocessing.get_context("spawn")
    barrier, results = ctx.Barrier(n_proc), ctx.Queue()
    procs = [
        ctx.Process(target=_writer, args=(str(tmp_path / "out"), n_tries, k, barrier, results))
        for k in range(n_proc)
    ]
    for p in procs:
        p.start()
    got = [results.get(timeout=120) for _ in range(n_proc * n_tries)]
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    for i in range(n_tries):
        outcomes = [(who, what) for j, who, what in got if j == i]
        winners = [who for who, what in outcomes if what == "won"]
        assert len(winners) == 1, outcomes
        assert sorted(what for _, what in outcomes) == ["refused"] * (n_proc - 1) + ["won"]
        text = (tmp_path / f"out_{i}.txt").read_text(encoding="utf-8")
        assert text == f"writer {winners[0]}\n" * 200
    assert not list(tmp_path.glob(".*.part"))  # no temporary file stays behind


def test_concurrent_process_runs_one_winner(sim_study, tmp_path):
    """Three ``gaitcal process`` runs to one --out: one succeeds, two are refused."""
    out = tmp_path / "strides.csv"
    cmd = [sys.executable, "-m", "calib.cli", "process", str(sim_study), "--out", str(out)]
    procs = [
        subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        for _ in range(3)
    ]
    done = []
    for p in procs:
        _, err = p.communicate(timeout=300)
        done.append((p.returncode, err))
    codes = sorted(rc for rc, _ in done)
    assert codes == [0, 2, 2], done
    for rc, err in done:
        if rc == 2:
            assert "output exists" in err and str(out) in err
            assert "Traceback" not in err
    assert len(pd.read_csv(out)) > 0


def test_output_written_meanwhile_is_kept(tmp_path):
    p = tmp_path / "x.csv"
    with pytest.raises(OutputError, match="output exists"):
        with atomic_path(p) as tmp:
            tmp.write_text("mine\n")
            p.write_text("theirs\n")  # another run got there first
    assert p.read_text() == "theirs\n"
    assert _listing(tmp_path) == ["x.csv"]
    with atomic_path(p, force=True) as tmp:
        tmp.write_text("mine\n")
    assert p.read_text() == "mine\n"


def test_output_set_claims_all_or_none(tmp_path):
    (tmp_path / "b.csv").write_text("old\n")
    with pytest.raises(OutputError, match="b.csv"):
        with output_set() as claim:
            claim(tmp_path / "a.csv").write_text("a\n")
            claim(tmp_path / "b.csv").write_text("b\n")
    assert _listing(tmp_path) == ["b.csv"]  # a.csv was removed again, b.csv kept
    assert (tmp_path / "b.csv").read_text() == "old\n"
    with pytest.raises(OutputError, match="two outputs"):
        with output_set() as claim:
            claim(tmp_path / "c.csv")
            claim(tmp_path / "." / "c.csv")
    assert _listing(tmp_path) == ["b.csv"]


def test_write_error_names_the_output_and_leaves_nothing(tmp_path):
    with pytest.raises(OutputError, match=r"b\.csv'.*No space left"):
        with output_set() as claim:
            claim(tmp_path / "a.csv").write_text("a\n")
            tmp = claim(tmp_path / "b.csv")
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp))
    assert _listing(tmp_path) == []


# ----------------------------------------------------------------------------- the commands


def test_out_and_summary_on_one_path_refused(sim_study, tmp_path, capsys):
    out = tmp_path / "x.csv"
    assert main(["process", str(sim_study), "--out", str(out), "--summary", str(out)]) == 2
    assert "two outputs" in capsys.readouterr().err
    assert not out.exists()


def test_out_that_is_a_folder(sim_study, tmp_path, capsys):
    assert main(["process", str(sim_study), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"'{tmp_path}': is a folder" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "file").write_text("")
    assert main(["process", str(sim_study), "--out", str(tmp_path / "file" / "x.csv")]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_plots_obey_force(sim_study, tmp_path, capsys):
    manifest = _one_leg_manifest(sim_study, tmp_path, [("S1", "T1")])
    plots = tmp_path / "plots"
    plots.mkdir()
    old = plots / "S1_T1_left_jerkage.png"
    old.write_bytes(b"keep me")
    argv = ["process", str(manifest), "--out", str(tmp_path / "s.csv"), "--plots", str(plots)]
    assert main(argv) == 2
    assert "output exists" in capsys.readouterr().err
    assert old.read_bytes() == b"keep me" and not (tmp_path / "s.csv").exists()
    assert main([*argv, "--force"]) == 0
    assert old.read_bytes()[:4] == b"\x89PNG"


def test_manifest_names_stay_inside_the_plots_folder(sim_study, tmp_path, capsys):
    """Names such as ``/abs/path`` and ``../..`` become one file name each, inside the
    folder; ``C 1`` and ``C_1`` keep two files; a formula-like name is neutralised."""
    names = [("/abs/path", "../.."), ("C 1", "T"), ("C_1", "T"), ("=cmd|' /C calc'!A0", "T")]
    manifest = _one_leg_manifest(sim_study, tmp_path, names)
    plots = tmp_path / "deep" / "plots"
    out = tmp_path / "s.csv"
    assert main(["process", str(manifest), "--out", str(out), "--plots", str(plots)]) == 0
    files = _listing(plots)
    # per leg a trajectory and a jerkage figure, per trial the strides over time
    assert len(files) == 3 * len(names)
    assert all("/" not in f and not f.startswith(".") for f in files)
    assert _listing(tmp_path / "deep") == ["plots"] + [f"plots/{f}" for f in files]
    table = pd.read_csv(out, dtype=str, keep_default_na=False)
    assert set(table["subject"]) == {"/abs/path", "C 1", "C_1", "'=cmd|' /C calc'!A0"}


def test_names_that_collide_on_a_case_blind_disk_refused(sim_study, tmp_path, capsys):
    manifest = _one_leg_manifest(sim_study, tmp_path, [("S01", "T"), ("s01", "T")])
    argv = [
        "process",
        str(manifest),
        "--out",
        str(tmp_path / "s.csv"),
        "--plots",
        str(tmp_path / "p"),
    ]
    assert main(argv) == 2
    assert "would share the name" in capsys.readouterr().err
    assert not (tmp_path / "s.csv").exists()


@pytest.mark.parametrize(
    "names",
    [
        ["/abs/path", "abs/path", "abs%2Fpath", "%2Fabs%2Fpath"],
        ["..", ".", "...", "%2E.", "", " "],
        ["C 1", "C_1", "C%201", "c 1"],
        ["a" * 300, "a" * 299 + "b", "\u00e9", "e\u0301", "\x00", "\n"],
    ],
)
def test_safe_name_is_injective_and_never_a_path(names):
    made = [safe_name(n) for n in names]
    assert len(set(made)) == len(names)
    for m in made:
        assert "/" not in m and "\\" not in m and "\x00" not in m
        assert not m.startswith(".") and 0 < len(m) <= 120
        assert Path(m).name == m


def test_check_distinct_names():
    check_distinct_names(["C 1", "C_1"], "subjects", "m.csv")
    with pytest.raises(OutputError, match="'S01' and 's01'"):
        check_distinct_names(["S01", "s01"], "subjects", "m.csv")


def test_formula_cells_neutralised():
    frame = pd.DataFrame(
        {
            "subject": ["=1+2", "+A1", "-cmd", "@SUM(A1)", "\tx", "ok", "-0.5", "+3", "a=b"],
            "n": range(9),
        }
    )
    got = neutralise_formulas(frame)
    assert list(got["subject"]) == [
        "'=1+2",
        "'+A1",
        "'-cmd",
        "'@SUM(A1)",
        "'\tx",
        "ok",
        "-0.5",
        "+3",
        "a=b",
    ]
    assert list(got["n"]) == list(range(9))
    assert list(frame["subject"])[0] == "=1+2"  # the caller's frame unchanged


# ----------------------------------------------------------------------------- OS errors


def test_read_only_folder_is_one_line(sim_study, tmp_path, capsys):
    with _tmpfs(tmp_path / "ro", "ro,size=1m") as ro:
        assert main(["process", str(sim_study), "--out", str(ro / "s.csv")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(ro) in err and "Read-only" in err
        assert _listing(ro) == []


def test_full_disk_leaves_nothing_half_written(sim_study, tmp_path, capsys):
    """evaluate onto a disk too small for its set: one line naming a path, exit 2, and
    no file of the set left (the audit found a valid-looking partial set)."""
    with _tmpfs(tmp_path / "full", "size=48k") as full:
        rc = main(["evaluate", str(sim_study), "--out", str(full / "ev"), "--figures", "first"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2
        assert len(err) == 1 and "No space left" in err[0] and str(full) in err[0]
        assert [f for f in _listing(full) if not (full / f).is_dir()] == []


def test_process_full_disk(sim_study, tmp_path, capsys):
    with _tmpfs(tmp_path / "full", "size=8k") as full:
        argv = [
            "process",
            str(sim_study),
            "--out",
            str(full / "s.csv"),
            "--summary",
            str(full / "t.csv"),
        ]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "No space left" in err[0]
        assert _listing(full) == []


def test_os_error_while_writing_in_process(sim_study, tmp_path, capsys, monkeypatch):
    """Where no tmpfs can be mounted: the disk fills while the summary is written."""
    import pipeline._atomic as atomic

    real = atomic.write_csv
    calls = []

    def fill(frame, path):
        calls.append(path)
        if len(calls) == 2:
            Path(path).write_text("half")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        real(frame, path)

    monkeypatch.setattr(atomic, "write_csv", fill)
    argv = [
        "process",
        str(sim_study),
        "--out",
        str(tmp_path / "s.csv"),
        "--summary",
        str(tmp_path / "t.csv"),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"'{tmp_path / 't.csv'}'" in err and "No space left" in err
    assert _listing(tmp_path) == []


# ----------------------------------------------------------------------------- units


def _relabel(
    sim_manifest: Path, dest: Path, acc_factor: float, gyr_factor: float, names=None
) -> Path:
    """The simulated study's first trial with its IMU values scaled (``acc_factor``
    1/9.81: the values in g under the m_s2 names) and the column names kept."""
    rows = pd.read_csv(sim_manifest, dtype=str, keep_default_na=False)
    rows = rows[rows["trial"] == rows["trial"].iloc[0]]
    rows = rows[rows["subject"] == rows["subject"].iloc[0]].copy()
    for i, r in rows.iterrows():
        src = sim_manifest.parent / r["imu_path"]
        data = pd.read_csv(src)
        acc = [c for c in data.columns if c.startswith("acc_")]
        gyr = [c for c in data.columns if c.startswith("gyr_")]
        data[acc] *= acc_factor
        data[gyr] *= gyr_factor
        if names:
            data.columns = [names.get(c, c) for c in data.columns]
        out = dest / src.name
        data.to_csv(out, index=False)
        rows.loc[i, "imu_path"] = str(out)
        rows.loc[i, "mocap_path"] = str((sim_manifest.parent / r["mocap_path"]).resolve())
    path = dest / "manifest.csv"
    rows.to_csv(path, index=False)
    return path


G = 9.80665


@pytest.mark.parametrize(
    ("acc_factor", "gyr_factor", "names", "expect"),
    [
        (
            1 / G,
            1.0,
            None,
            r"gravity at rest reads 1\.0\d* m/s\^2.*values are in g; name the columns acc_\*_g",
        ),
        (
            1.0,
            1.0,
            {f"acc_{a}_m_s2": f"acc_{a}_g" for a in "xyz"},
            r"read as g .*gravity at rest reads 9[0-9]\.\d+ .*values are in m_s2",
        ),
        (1.0, 180 / 3.141592653589793, None, r"angular rate read as rad_s .*values are in deg_s"),
        (
            1.0,
            1.0,
            {f"gyr_{a}_rad_s": f"gyr_{a}_deg_s" for a in "xyz"},
            r"angular rate read as deg_s .*slower than 0\.1\d+ rad/s.*values are in rad_s",
        ),
    ],
    ids=["g_as_m_s2", "m_s2_as_g", "deg_s_as_rad_s", "rad_s_as_deg_s"],
)
@pytest.mark.parametrize("command", ["process", "evaluate"])
def test_units_refused_where_numbers_are_made(
    sim_study, tmp_path, capsys, acc_factor, gyr_factor, names, expect, command
):
    manifest = _relabel(sim_study, tmp_path, acc_factor, gyr_factor, names)
    out = tmp_path / ("s.csv" if command == "process" else "ev")
    assert main([command, str(manifest), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert str(manifest) in err and re.search(expect, err), err
    assert not out.exists()
    # inspect's verdict is the same function's
    imu = pd.read_csv(manifest)["imu_path"].iloc[0]
    assert main(["inspect", imu, "--fs", "256", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["units_ok"] is False


def test_units_refused_by_calibrate(sim_study, tmp_path, capsys):
    manifest = _relabel(sim_study, tmp_path, 1 / G, 1.0)
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(manifest), "--objective", "mocap", "--out", str(out)]) == 2
    assert "values are in g" in capsys.readouterr().err
    assert not out.exists()


def test_units_refused_by_cohort(sim_study, tmp_path, capsys):
    """cohort reads each subject's recordings through the same check: every subject's
    status names the units and the fix, the exit code is 2, the summary still written."""
    manifest = _relabel(sim_study, tmp_path, 1 / G, 1.0)
    out = tmp_path / "fits"
    assert main(["cohort", str(manifest), "--out", str(out), "--quiet"]) == 2
    cap = capsys.readouterr()
    assert "1 of 1 subjects not calibrated" in cap.err and "Traceback" not in cap.err
    assert "values are in g; name the columns acc_*_g" in cap.out
    summary = pd.read_csv(out / "summary.csv")
    assert summary["status"].str.startswith("InputError").all()


def test_right_units_pass_the_check(sim_study, capsys):
    from pipeline.io import read_study, units_verdict

    for t in read_study(sim_study).trials:
        for leg in t.legs:
            v = units_verdict(leg)
            assert v.ok and v.gravity.verdict == "ok" and 1.0 < v.gyr_p99_rad_s < 15.0


# ----------------------------------------------------------------------------- gaps


@pytest.fixture(scope="module")
def stamped_leg(sim_study, tmp_path_factory) -> Path:
    """The simulated study's S01 left leg with time stamps (256 Hz), and its strides."""
    rows = pd.read_csv(sim_study, dtype=str, keep_default_na=False)
    row = rows[(rows["subject"] == "S01") & (rows["side"] == "left")].iloc[0]
    data = pd.read_csv(sim_study.parent / row["imu_path"])
    data.insert(0, "time_s", [k / 256.0 for k in range(len(data))])
    out = tmp_path_factory.mktemp("gaps") / "whole.csv"
    data.to_csv(out, index=False)
    return out


def _strides_of(path: Path, tmp_path: Path, capsys) -> tuple[pd.DataFrame, str]:
    out = tmp_path / f"{path.stem}_strides.csv"
    assert main(["process", str(path), "--out", str(out), "--force"]) == 0
    return pd.read_csv(out, keep_default_na=False), capsys.readouterr().err


def _with_gap(src: Path, dest: Path, at: int, n_rows: int, lost_s: float) -> Path:
    data = pd.read_csv(src)
    data = data.drop(index=range(at, at + n_rows))
    data.loc[data.index >= at + n_rows, "time_s"] += lost_s - n_rows / 256.0
    data.to_csv(dest, index=False)
    return dest


def test_short_gap_ends_the_bout(stamped_leg, tmp_path, capsys):
    """0.5 s (128 samples) lost mid-walk: the stride over it has no length and is
    flagged gap; every later stride keeps its length (within 3 cm of the whole file's)
    and is not flagged for it; the console says so."""
    whole, _ = _strides_of(stamped_leg, tmp_path, capsys)
    gapped, err = _strides_of(
        _with_gap(stamped_leg, tmp_path / "gap.csv", 1500, 128, 0.5), tmp_path, capsys
    )
    assert "a gap of 0.5 s (128 samples lost) ends the walking bout" in err
    over = gapped[(gapped["t_start_s"] < 1500 / 256) & (gapped["t_end_s"] > 1628 / 256)]
    assert (
        len(over) == 1
        and "gap" in over["stride_flags"].iloc[0]
        and over["length_horizontal_m"].iloc[0] == ""
    )
    after = gapped[gapped["t_start_s"] >= 1628 / 256].merge(
        whole, on="t_start_s", suffixes=("", "_whole")
    )
    assert len(after) >= 4
    assert (after["stride_flags"] == after["stride_flags_whole"]).all()
    assert (
        after["length_horizontal_m"].astype(float)
        - after["length_horizontal_m_whole"].astype(float)
    ).abs().max() < 0.03


def test_long_gap_splits_the_recording(stamped_leg, tmp_path, capsys):
    """1000 s lost: the recording is split there, the pieces processed on their own (no
    stride in the gap, strides on both sides), and the console says so."""
    whole, _ = _strides_of(stamped_leg, tmp_path, capsys)
    gapped, err = _strides_of(
        _with_gap(stamped_leg, tmp_path / "gap.csv", 1500, 128, 1000.0), tmp_path, capsys
    )
    assert "a gap of 1000 s (256000 samples lost) splits the recording" in err
    t0, t1 = 1500 / 256, 1500 / 256 + 1000.0
    assert not ((gapped["t_end_s"] > t0) & (gapped["t_start_s"] < t1)).any()
    before = gapped[gapped["t_end_s"] <= t0]
    after = gapped[gapped["t_start_s"] >= t1]
    assert len(before) >= 1 and len(after) >= 5
    late = whole[whole["t_start_s"] >= 8.0]["length_horizontal_m"].astype(float).to_numpy()
    got = (
        after[after["t_start_s"] >= t1 - 1628 / 256 + 8.0]["length_horizontal_m"]
        .astype(float)
        .to_numpy()
    )
    assert len(got) == len(late) and abs(got - late).max() < 0.03


def _stamped_study(sim_manifest: Path, dest: Path, name: str, gap=None) -> Path:
    """The simulated H01/T01 (both legs) with time stamps at 256 Hz; ``gap``
    ``(at, n_rows, lost_s)`` drops rows from the left leg as :func:`_with_gap`."""
    rows = pd.read_csv(sim_manifest, dtype=str, keep_default_na=False)
    rows = rows[(rows["subject"] == "H01") & (rows["trial"] == "T01")].copy()
    for i, r in rows.iterrows():
        data = pd.read_csv(sim_manifest.parent / r["imu_path"])
        data.insert(0, "time_s", [k / 256.0 for k in range(len(data))])
        if gap is not None and r["side"] == "left":
            at, n_rows, lost_s = gap
            data = data.drop(index=range(at, at + n_rows))
            data.loc[data.index >= at + n_rows, "time_s"] += lost_s - n_rows / 256.0
        path = dest / f"{name}_{r['side']}.csv"
        data.to_csv(path, index=False)
        rows.loc[i, "imu_path"] = str(path)
        rows.loc[i, "mocap_path"] = str((sim_manifest.parent / r["mocap_path"]).resolve())
    out = dest / f"{name}.csv"
    rows.to_csv(out, index=False)
    return out


@pytest.mark.parametrize(
    ("n_rows", "lost_s", "what"),
    [(128, 0.5, "ends the walking bout"), (128, 1000.0, "splits the recording")],
    ids=["bout", "split"],
)
def test_calibrate_refuses_a_gap_that_ends_a_bout(
    sim_study, tmp_path, capsys, n_rows, lost_s, what
):
    """A gap that process honours by ending the bout (over 0.05 s) or splitting the
    recording (over 3 s) cannot be left out by the twin (one bout per recording):
    calibrate refuses in one line naming the file, the trial, the gap and the fix."""
    manifest = _stamped_study(sim_study, tmp_path, "g", gap=(1500, n_rows, lost_s))
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(manifest), "--objective", "mocap", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "Traceback" not in err and "g_left.csv' (H01/T01 left): samples 1500-" in err
    assert f"({n_rows if lost_s < 1 else 256000} samples lost) {what} in process" in err
    assert "cut the recording at the gap" in err and "--trials" in err
    assert not out.exists()


def test_calibrate_targets_leave_out_the_stride_over_a_gap(sim_study, tmp_path):
    """A short gap (10 samples, 0.04 s: flagged by process, not a bout's end): the first
    fit problem of calibrate has no target on the stride over it, says so in its notes,
    and keeps every other target as it is without the gap (the twin's stride lengths
    there within 3 cm, the references within 1 mm)."""
    import numpy as np

    from calib.calibrate import CalibrationSpec, initial_problem
    from calib.calibrate.structure import hard_lengths
    from pipeline.io import read_study

    spec = CalibrationSpec({"mocap": 1.0})
    clean = initial_problem(read_study(_stamped_study(sim_study, tmp_path, "c")).trials, spec)
    gapped = initial_problem(
        read_study(_stamped_study(sim_study, tmp_path, "g", gap=(1500, 10, 10 / 256))).trials,
        spec,
    )
    assert any("samples 1500-1510: a gap of 0.0391 s" in n for n in gapped.notes)
    i = [leg.recording.side for leg in gapped.legs].index("left")
    s_gap = gapped.runs.results[i].strides
    s_clean = clean.runs.results[i].strides
    over = (s_gap.i_start < 1510) & (s_gap.i_end > 1500)
    assert over.sum() == 1 and "gap" in s_gap.flags[int(np.flatnonzero(over)[0])]
    t_gap, t_clean = gapped.problem.targets, clean.problem.targets
    k = int(np.flatnonzero(over)[0])
    assert not t_gap.ref_mask[i, k] and t_clean.ref_mask[i, k]
    len_gap = hard_lengths(gapped.batch, gapped.values, gapped.index, "horizontal")[i]
    len_clean = hard_lengths(clean.batch, clean.values, clean.index, "horizontal")[i]
    assert s_gap.n == s_clean.n
    others = np.flatnonzero(~over & np.asarray(t_gap.ref_mask[i, : s_gap.n]))
    assert others.size >= 2
    assert np.array_equal(t_clean.ref_mask[i, others], t_gap.ref_mask[i, others])
    assert np.abs(t_gap.ref_length_m[i, others] - t_clean.ref_length_m[i, others]).max() < 1e-3
    assert np.abs(len_gap[others] - len_clean[others]).max() < 0.03


# ----------------------------------------------------------------------------- calibration


def _rate_calibration(path: Path, fs_hz: float) -> Path:
    from pipeline.calibration import Calibration, FittedValue, write_calibration

    cal = Calibration(
        devices={
            dev: {
                "side": side,
                "fs_effective_hz": FittedValue(fs_hz, 0.01),
                "scale": FittedValue(1.0, 0.001),
            }
            for dev, side in (("BR01-L", "left"), ("BR01-R", "right"))
        },
        provenance={
            "objectives": [{"name": "mocap", "weight": 1.0}],
            "software": "test",
            "created": "2026-12-18",
        },
    )
    write_calibration(cal, path)
    return path


@pytest.mark.parametrize("command", ["process", "evaluate"])
def test_calibrated_rate_far_from_nominal_refused_unless_forced(
    sim_study, tmp_path, capsys, command
):
    cal = _rate_calibration(tmp_path / "cal.json", 256.0 * 1.17)
    out = tmp_path / ("s.csv" if command == "process" else "ev")
    argv = [command, str(sim_study), "--calibration", str(cal), "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "+17.0 % off the nominal rate (256 Hz)" in err and "--allow-far-rate" in err
    assert not out.exists()
    if command == "process":
        assert main([*argv, "--allow-far-rate"]) == 0
        assert out.is_file()  # applied when forced


def test_calibrated_rate_near_nominal_applied(sim_study, tmp_path, capsys):
    cal = _rate_calibration(tmp_path / "cal.json", 256.0 * 1.004)
    out, summary = tmp_path / "s.csv", tmp_path / "t.csv"
    argv = [
        "process",
        str(sim_study),
        "--calibration",
        str(cal),
        "--out",
        str(out),
        "--summary",
        str(summary),
    ]
    assert main(argv) == 0
    used = pd.read_csv(summary)
    assert (used["fs_source"] == "calibration").all() and (
        abs(used["fs_used_hz"] - 257.024) < 1e-6
    ).all()


def test_calibration_leaving_a_leg_without_strides_is_not_written(sim_study, tmp_path):
    pytest.importorskip("jax")
    from calib.calibrate.export import check_applies
    from pipeline.calibration import Calibration, FittedValue
    from pipeline.errors import FitError
    from pipeline.io import read_study
    from pipeline.mounts import MountSettings

    trials = [t for t in read_study(sim_study).trials if t.subject == "S01"]
    prov = {
        "objectives": [{"name": "mocap", "weight": 1.0}],
        "software": "test",
        "created": "2026-12-18",
    }
    devices = {
        dev: {
            "side": side,
            "fs_effective_hz": FittedValue(256.0, 0.01),
            "scale": FittedValue(1.0, 0.001),
        }
        for dev, side in (("BR01-L", "left"), ("BR01-R", "right"))
    }
    good = Calibration(devices=devices, provenance=prov)
    check_applies(trials, good, MountSettings(), tmp_path / "cal.json")  # strides on both legs
    bad = Calibration(
        devices=devices,
        wearers={"S01": {"left": {"stationary_threshold_m_s2": FittedValue(0.001, 0.0001)}}},
        provenance=prov,
    )
    with pytest.raises(
        FitError, match=r"cal\.json': not written: with the fitted values, .*S01/T01 left"
    ):
        check_applies(trials, bad, MountSettings(), tmp_path / "cal.json")
    far = Calibration(
        devices={
            **devices,
            "BR01-L": {**devices["BR01-L"], "fs_effective_hz": FittedValue(300.0, 0.01)},
        },
        provenance=prov,
    )
    with pytest.raises(FitError, match=r"not written: .*\+17\.2 % off the nominal"):
        check_applies(trials, far, MountSettings(), tmp_path / "cal.json")
    assert not (tmp_path / "cal.json").exists()


# ----------------------------------------------------------------------------- cohort


def _fake_record(subject: str, ok: bool = True) -> dict:
    rec = {
        "schema": "gaitcal.cohort/1",
        "subject": subject,
        "status": "ok" if ok else "FitError: fake",
    }
    if ok:
        rec.update(
            params=[],
            n_strides={"left": 3, "right": 3},
            before={},
            after={},
            cost_before=1.0,
            cost_after=0.5,
            converged=True,
            fit_s=0.0,
            edges=[],
            calibration={"provenance": {"settings": {}}},
        )
    return rec


@pytest.fixture
def cohort_study(sim_study, tmp_path):
    """A copy of the simulated study (two subjects) and a stand-in for the fit that
    records which subjects it was asked to fit (the real fit is test_cohort's)."""
    import shutil

    import calib.cohort as cohort

    study = tmp_path / "study"
    shutil.copytree(sim_study.parent, study)
    calls: list[str] = []
    failing: set[str] = set()

    def task(manifest, subject, spec_json):
        calls.append(subject)
        return _fake_record(subject, ok=subject not in failing)

    mp = pytest.MonkeyPatch()
    mp.setattr(cohort, "subject_task", task)
    yield study / "manifest.csv", calls, failing
    mp.undo()


def test_cohort_resume_refits_exactly_what_changed(cohort_study, tmp_path, capsys):
    manifest, calls, _ = cohort_study
    out = tmp_path / "fits"
    argv = ["cohort", str(manifest), "--out", str(out), "--quiet"]
    assert main(argv) == 0 and sorted(calls) == ["H01", "S01"]
    calls.clear()
    assert main(argv) == 0 and calls == []  # nothing changed: nothing refitted
    rows = pd.read_csv(manifest, dtype=str, keep_default_na=False)
    imu = manifest.parent / rows[rows["subject"] == "S01"]["imu_path"].iloc[0]
    imu.write_text(imu.read_text() + imu.read_text().splitlines()[-1] + "\n")  # one more sample
    assert main(argv) == 0 and calls == ["S01"]
    calls.clear()
    rows[~((rows["subject"] == "H01") & (rows["side"] == "right"))].to_csv(manifest, index=False)
    capsys.readouterr()
    assert main(argv) == 0 and calls == ["H01"]  # a leg's row removed from H01
    err = capsys.readouterr().err
    assert "subject H01: its manifest rows, recordings or the settings changed" in err
    assert "subject S01" not in err


def test_cohort_corrupt_result_is_refitted_and_named(cohort_study, tmp_path, capsys):
    manifest, calls, _ = cohort_study
    out = tmp_path / "fits"
    argv = ["cohort", str(manifest), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    calls.clear()
    result = out / "subjects" / "H01.json"
    result.write_text(result.read_text()[:40])  # truncated
    capsys.readouterr()
    assert main(argv) == 0 and calls == ["H01"]
    assert f"'{result}' is not a readable result" in capsys.readouterr().err
    assert json.loads(result.read_text())["status"] == "ok"


def test_cohort_exit_code_when_a_subject_failed(cohort_study, tmp_path, capsys):
    manifest, calls, failing = cohort_study
    failing.add("S01")
    out = tmp_path / "fits"
    assert main(["cohort", str(manifest), "--out", str(out), "--quiet"]) == 2
    captured = capsys.readouterr()
    assert "1 of 2 subjects not calibrated" in captured.err
    summary = pd.read_csv(out / "summary.csv")  # written all the same
    assert set(summary[summary["status"] != "ok"]["subject"]) == {"S01"}


def test_cohort_colliding_subject_names_refused_up_front(cohort_study, tmp_path, capsys):
    manifest, calls, _ = cohort_study
    rows = pd.read_csv(manifest, dtype=str, keep_default_na=False)
    rows.loc[rows["subject"] == "S01", "subject"] = "h01"
    rows.to_csv(manifest, index=False)
    out = tmp_path / "fits"
    assert main(["cohort", str(manifest), "--out", str(out), "--quiet"]) == 2
    assert "'H01' and 'h01' would share one output file" in capsys.readouterr().err
    assert calls == [] and not out.exists()


def test_cohort_corrupt_settings_file_is_one_line(cohort_study, tmp_path, capsys):
    manifest, calls, _ = cohort_study
    out = tmp_path / "fits"
    argv = ["cohort", str(manifest), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    (out / "cohort.json").write_text('{"schema": "gaitcal.coh')
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"'{out / 'cohort.json'}'" in err and "--force" in err


# ----------------------------------------------------------------------------- inputs


@pytest.mark.parametrize("command", ["process", "inspect"])
def test_endless_device_refused(command, tmp_path, capsys):
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero on this machine")
    argv = [command, "/dev/zero"] + (
        ["--out", str(tmp_path / "s.csv")] if command == "process" else []
    )
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "'/dev/zero': is not a regular file" in err and len(err.splitlines()) == 1


def test_huge_input_refused(tmp_path, capsys, monkeypatch):
    import pipeline.io._csv as csvmod

    monkeypatch.setattr(csvmod, "MAX_INPUT_BYTES", 1000)
    p = tmp_path / "big.csv"
    p.write_text(
        "acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s\n"
        + "0,0,9.81,0,0,0\n" * 200
    )
    assert main(["inspect", str(p), "--fs", "256"]) == 2
    assert "GAITCAL_MAX_INPUT_BYTES" in capsys.readouterr().err


HEADER = "acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s\n"


@pytest.mark.parametrize(
    ("encoding", "expect"),
    [
        ("utf-16", "is UTF-16 text"),
        ("utf-16-le", "UTF-16 (little-endian)"),
        ("utf-16-be", "UTF-16 (big-endian)"),
    ],
)
def test_utf16_named(tmp_path, capsys, encoding, expect):
    p = tmp_path / "u16.csv"
    p.write_bytes((HEADER + "0.1,0.2,9.81,0,0,0\n" * 50).encode(encoding))
    assert main(["inspect", str(p), "--fs", "256"]) == 2
    err = capsys.readouterr().err
    assert expect in err and "save it as UTF-8" in err


def test_semicolons_and_decimal_commas_named(tmp_path, capsys):
    p = tmp_path / "semi.csv"
    p.write_text(HEADER.replace(",", ";") + "0,1;0,2;9,81;0;0;0,5\n" * 50)
    assert main(["inspect", str(p), "--fs", "256"]) == 2
    assert "separated by semicolons" in capsys.readouterr().err
    m = tmp_path / "manifest.csv"
    m.write_text("subject;trial;side;imu_path;fs_nominal_hz\nS1;T1;left;semi.csv;256,0\n")
    assert main(["process", str(m), "--out", str(tmp_path / "s.csv")]) == 2
    err = capsys.readouterr().err
    assert "separated by semicolons" in err, err


def test_manifest_without_imu_path_recognised(tmp_path, capsys):
    m = tmp_path / "manifest.csv"
    m.write_text("subject,trial,side,path,fs_nominal_hz\nS1,T1,left,a.csv,256\n")
    for command in ("process", "evaluate"):
        assert main([command, str(m), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert "looks like a manifest" in err and "no imu_path" in err


def test_messages_echo_only_a_short_sanitised_excerpt(tmp_path, capsys):
    secret = "password=hunter2-" + "x" * 80
    p = tmp_path / "odd.csv"
    p.write_text(f"{secret},b\n1,2\n")
    assert main(["inspect", str(p), "--fs", "256"]) == 2
    err = capsys.readouterr().err
    assert "x" * 30 not in err and len(err) < 400


@pytest.mark.parametrize(
    ("content", "expect"),
    [
        ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
        (None, "is not a regular file"),
        ("{", "not valid JSON"),
    ],
    ids=["deep", "device", "truncated"],
)
def test_bad_calibration_file_is_one_line(sim_study, tmp_path, capsys, content, expect):
    if content is None:
        cal = Path("/dev/zero")
        if not cal.exists():
            pytest.skip("no /dev/zero on this machine")
    else:
        cal = tmp_path / "cal.json"
        cal.write_text(content)
    assert (
        main(
            ["process", str(sim_study), "--calibration", str(cal), "--out", str(tmp_path / "s.csv")]
        )
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expect in err and str(cal) in err


@pytest.mark.parametrize("command", ["calibrate", "convert"])
def test_other_outputs_that_are_folders(sim_study, tmp_path, capsys, command):
    rows = pd.read_csv(sim_study, dtype=str, keep_default_na=False)
    imu = str(sim_study.parent / rows["imu_path"].iloc[0])
    argv = {
        "calibrate": ["calibrate", str(sim_study), "--objective", "mocap", "--out", str(tmp_path)],
        "convert": ["convert", imu, "--fs", "256", "--out", str(tmp_path)],
    }[command]
    if command == "calibrate":
        pytest.importorskip("jax")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert f"'{tmp_path}': is a folder" in err and len(err.splitlines()) == 1


def test_cluster_recipe_uses_tls_and_the_local_cluster_no_dashboard(
    cohort_study, tmp_path, monkeypatch
):
    """The README's multi-machine recipe runs over TLS (no plain tcp:// scheduler) and
    says why, its dashboard on the scheduler's machine only; `--workers N` starts its
    local cluster on 127.0.0.1 without a dashboard."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    recipe = readme[readme.index("dask scheduler") - 2000 : readme.index("--scheduler tls://")]
    assert "Use TLS" in recipe and "runs code on your machines" in recipe
    assert "--protocol tls" in recipe and "--tls-ca-file" in recipe
    assert not re.search(r"tcp://\w", readme)  # tcp:// is named only as what not to use
    assert "--dashboard-address 127.0.0.1:" in recipe
    import distributed

    seen = {}

    class Stub:
        def __init__(self, **kwargs):
            seen.update(kwargs)
            raise OSError("stub cluster")

    monkeypatch.setattr(distributed, "LocalCluster", Stub)
    manifest, _, _ = cohort_study
    argv = ["cohort", str(manifest), "--out", str(tmp_path / "f"), "--workers", "2", "--quiet"]
    try:
        main(argv)
    except OSError:
        pass
    assert seen.get("host") == "127.0.0.1" and seen.get("dashboard_address", "x") is None


def test_cohort_status_is_class_and_bounded_message():
    from calib.cohort import STATUS_MAX_CHARS, _status
    from pipeline.errors import InputError

    s = _status(
        InputError("'a.csv', line 2: bad\x1b[31m cell\nsecond line"),
        "'a.csv', line 2: bad\x1b[31m cell\nsecond line",
    )
    assert s == "InputError: 'a.csv', line 2: bad?[31m cell"
    assert len(_status(InputError("x"), "y" * 5000)) <= STATUS_MAX_CHARS + len("InputError: ")
    assert _status(InputError(""), "") == "InputError"


# ----------------------------------------------------------------------------- mocap of another trial


def _mocap_swapped(manifest: Path, dest: Path, rows_of, mocap_of: str | None) -> Path:
    """``manifest``'s rows chosen by ``rows_of(frame)``, paths made absolute, their
    ``mocap_path`` taken from the same subject's trial ``mocap_of`` (None: their own)."""
    rows = pd.read_csv(manifest, dtype=str, keep_default_na=False)
    for col in ("imu_path", "mocap_path"):
        rows[col] = [str((manifest.parent / p).resolve()) for p in rows[col]]
    keep = rows[rows_of(rows)].copy()
    if mocap_of is not None:
        same = (rows["trial"] == mocap_of) & (rows["subject"] == keep["subject"].iloc[0])
        by_side = rows[same].set_index("side")["mocap_path"]
        keep["mocap_path"] = [by_side[s] for s in keep["side"]]
    dest.parent.mkdir(parents=True, exist_ok=True)
    keep.to_csv(dest, index=False)
    return dest


@pytest.fixture(scope="module")
def two_trials(tmp_path_factory) -> Path:
    """The paper preset with two trials per wearer (the issue's case): its manifest."""
    out = tmp_path_factory.mktemp("sim2")
    args = ["simulate", "--preset", "paper", "--trials", "2", "--seed", "0", "--out", str(out)]
    assert main(args) == 0
    return out / "manifest.csv"


@pytest.mark.parametrize("subject", ["H01", "S01"])
def test_xcorr_on_another_trials_mocap_refused(two_trials, tmp_path, capsys, subject):
    """`evaluate --offset xcorr` on the trial's own mocap runs; on the same wearer's other
    trial (as alike as walks get on the simulator) it is refused in one line naming the
    mocap file, the trial, the figure and the fix, and writes nothing."""

    def rows_of(r):
        return (r["subject"] == subject) & (r["trial"] == "T01")

    own = _mocap_swapped(two_trials, tmp_path / "own.csv", rows_of, None)
    assert main(["evaluate", str(own), "--offset", "xcorr", "--out", str(tmp_path / "ev1")]) == 0
    capsys.readouterr()
    other = _mocap_swapped(two_trials, tmp_path / "other.csv", rows_of, "T02")
    out = tmp_path / "ev2"
    assert main(["evaluate", str(other), "--offset", "xcorr", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert f"{subject}_T02.csv' (trial {subject}/T01): this mocap does not look like" in err
    assert re.search(r"left \d\.\d\d \(r 0\.\d+ vs 0\.\d+, angular rate, needs 4\.3\)", err)
    assert "check mocap_path" in err and "mocap_offset_s" in err
    assert not out.exists()


def test_alignment_distinctness_separates_own_and_other_trial(two_trials):
    """The figure behind the refusal, per trial: the geometric mean over both legs of
    the distinctness is above MIN_DISTINCTNESS for each trial's own mocap and below it
    for the same wearer's other trial."""
    import dataclasses

    import numpy as np

    from pipeline.agreement import match_leg
    from pipeline.agreement.match import MIN_DISTINCTNESS
    from pipeline.io import read_study
    from pipeline.study import process_trial

    trials = {(t.subject, t.trial): t for t in read_study(two_trials).trials}
    for (subject, trial), t in trials.items():
        other = trials[(subject, "T02" if trial == "T01" else "T01")]
        run = process_trial(t)
        for mocap_of, own in ((t, True), (other, False)):
            swapped = dataclasses.replace(t, mocap=mocap_of.mocap, mocap_links=mocap_of.mocap_links)
            q = [
                match_leg(swapped, leg, offset="xcorr", check_offset=False).sync.distinctness
                for leg in run.legs.values()
            ]
            gm = float(np.exp(np.mean(np.log(q))))
            limit = MIN_DISTINCTNESS["angular rate"]
            assert (gm > limit) if own else (gm < limit), (subject, trial, own, q)


def test_xcorr_on_another_walks_vicon_refused_pyshoe(tmp_path, capsys):
    """On the real pyshoe walks (one Vicon marker: specific force), `--offset xcorr`
    finds the walk's own Vicon (offset within 20 ms of the dataset's 0) and refuses
    another walk's, in one line."""
    from conftest import shared_file

    manifest = shared_file("pyshoe-vicon/manifest.csv")
    walk = "2017-11-22-11-22-03"

    def rows_of(r):
        return r["trial"] == walk

    own = _mocap_swapped(manifest, tmp_path / "own.csv", rows_of, None)
    out = tmp_path / "ev1"
    assert main(["evaluate", str(own), "--offset", "xcorr", "--out", str(out)]) == 0
    capsys.readouterr()
    contacts = pd.read_csv(out / "contacts.csv")
    assert (contacts["offset_source"] == "xcorr").all()
    assert (contacts["offset_s"].abs() < 0.02).all()
    other = _mocap_swapped(manifest, tmp_path / "other.csv", rows_of, "2017-11-22-11-36-45")
    out = tmp_path / "ev2"
    assert main(["evaluate", str(other), "--offset", "xcorr", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert f"(trial pyshoe/{walk}): this mocap does not look like" in err
    assert "specific force, needs 1.4" in err
    assert not out.exists()


def test_formula_neutralising_of_mixed_columns_looks_at_every_text_cell():
    """Object columns that mix text with numbers, None and booleans, string and
    categorical columns: each cell is treated as the plain rule says (text that starts
    like a formula and is not a number gets its quote; anything else is kept)."""
    from pipeline._atomic import _formula_like

    frame = pd.DataFrame(
        {
            "mixed": ["=A1", 3, None, True, "-2", "-x", 2.5, "ok"],
            "text": pd.Series(["+1", "+y", "a", "@b", "", "\r", "=", "-"], dtype="string"),
            "cat": pd.Series(["=z", "q", "=z", "1", "-1", "-q", "q", "q"], dtype="category"),
        }
    )
    got = neutralise_formulas(frame)
    for c in frame.columns:
        for old, new in zip(frame[c].astype(object), got[c].astype(object), strict=True):
            want = "'" + old if _formula_like(old) else old
            assert new is want or new == want or (pd.isna(new) and pd.isna(want)), (c, old, new)
