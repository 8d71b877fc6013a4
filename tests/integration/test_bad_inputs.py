"""Issue 15 (items 4, 6, 7) end to end: every bad input in tests/data/bad/ gives exactly one line
``error: ...`` naming the file, and exit 2, in every command that reads that input.

(``bench sweep`` reads recordings in its workers and records a bad one as an error row of the
table, exit 1, as documented in docs/commands/sweep.md; it is checked here for the inputs it
loads up front: profiles, plants, flags, the output path.)
"""

from __future__ import annotations

import pathlib

import pytest

from bench.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[2]
BAD = ROOT / "tests" / "data" / "bad"
S = str(ROOT / "recordings" / "S.blf")
EL = str(ROOT / "dbc" / "c30_electric.yaml")
DI = str(ROOT / "dbc" / "c30_diesel.yaml")


def bench(argv: list[str], capsys) -> tuple[int, list[str]]:
    """Exit code and stderr lines of ``bench ARGV`` run in this process."""
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's errors
        rc = int(exc.code or 0)
    return rc, capsys.readouterr().err.splitlines()


def assert_one_error(argv: list[str], capsys, names: str) -> str:
    rc, err = bench(argv, capsys)
    assert rc == 2, (rc, err)
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert names in err[0], err[0]
    assert err[0].isprintable(), err[0]
    return err[0]


# ---- recordings (items 4 and 6) -------------------------------------------------------------

RECORDINGS = [
    "candump_fd_no_flags.log",
    "candump_fd_bad_flags.log",
    "candump_fd_odd_data.log",
    "candump_id_over_29_bits.log",
    "asc_classic_dlc9.asc",
    "trc_short_data.trc",
    "csv_short_data.csv",
    "csv_negative_dlc.csv",
]

#: every command that reads a recording (REC stands for it)
READERS = {
    "replay": ["replay", "REC", "--bus", "virtual:bad-inputs", "--speed", "max"],
    "forces": ["forces", "REC", "--vehicle", EL],
    "fit-gain": ["fit-gain", "REC", "--vehicle", DI],
    "fit-battery": ["fit-battery", "REC", "--vehicle", EL, "--plant", "c30_electric"],
    "simulate": ["simulate", "REC", "--vehicle", EL, "--plant", "c30_electric"],
    "run": ["run", "REC", "--vehicle", EL, "--plant", "c30_electric", "--duration", "1", "--quiet"],
    "run --no-offline": [
        "run",
        "REC",
        "--vehicle",
        EL,
        "--plant",
        "c30_electric",
        "--duration",
        "1",
        "--quiet",
        "--no-offline",
    ],
}


@pytest.mark.parametrize("command", sorted(READERS))
@pytest.mark.parametrize("case", RECORDINGS)
def test_bad_record_in_every_reader(case, command, capsys):
    argv = [str(BAD / case) if a == "REC" else a for a in READERS[command]]
    line = assert_one_error(argv, capsys, f"{BAD / case}:")
    assert line.split(f"{case}:", 1)[1].split(":", 1)[0].isdigit()  # file:LINE


def test_dash_from_log_names_the_bad_record(capsys):
    f = BAD / "candump_fd_no_flags.log"
    assert_one_error(["dash", "--from-log", f, "--vehicle", EL, "--duration", "2", "--ascii"], capsys, f"{f}:1:")


GOOD_FIRST = {
    "candump_fd_no_flags.log": "(0.5) can0 130##1AABB\n",
    "candump_id_over_29_bits.log": "(0.5) can0 12345678#00\n",
    "csv_negative_dlc.csv": None,
}


@pytest.mark.parametrize("case", sorted(GOOD_FIRST))
def test_replay_lenient_skips_and_counts(case, tmp_path, capsys):
    """--lenient: the bad record is skipped and counted (bad_records_skipped), the rest replayed."""
    import json

    text = (BAD / case).read_text()
    good = GOOD_FIRST[case]
    text = good + text if good else text + "2.0,0x123,0,0,0,2,AAE=\n"
    rec = tmp_path / case
    rec.write_text(text)
    stats = tmp_path / "stats.json"
    argv = ["replay", rec, "--bus", "virtual:bad-inputs", "--speed", "max", "--lenient", "--stats-json", stats]
    rc, err = bench(argv, capsys)
    assert rc == 0, err
    doc = json.loads(stats.read_text())
    assert doc["bad_records_skipped"] == 1 and doc["frames_sent"] == 1, doc


# ---- flags (items 4 and 5): one line, no usage dump ------------------------------------------

FLAG_CASES = [
    (["simulate", S, "--vehicle", EL, "--plant", "c30_electric", "--soc-initial", "nan"], "--soc-initial"),
    (["simulate", S, "--vehicle", EL, "--plant", "c30_electric", "--soc-initial", "-0.5"], "--soc-initial"),
    (["plant", "--plant", "c30_electric", "--bus", "virtual:x", "--soc-initial", "nan"], "--soc-initial"),
    (["run", S, "--vehicle", EL, "--plant", "c30_electric", "--soc-initial", "-0.5"], "--soc-initial"),
    (
        ["sweep", S, "--vehicle", EL, "--plant", "c30_electric", "--out", "x.csv", "--soc-initial", "nan"],
        "--soc-initial",
    ),
    (["simulate", S, "--vehicle", EL, "--plant", "c30_electric", "--mass-compensate", "nan"], "--mass-compensate"),
    (["forces", S, "--vehicle", EL, "--mass-compensate", "nan"], "--mass-compensate"),
    (["estimate", "--vehicle", EL, "--bus", "virtual:x", "--mass-compensate", "nan"], "--mass-compensate"),
    (
        ["sweep", S, "--vehicle", EL, "--plant", "c30_electric", "--out", "x.csv", "--mass-compensate", "nan"],
        "--mass-compensate",
    ),
]


@pytest.mark.parametrize("argv,flag", FLAG_CASES, ids=[f"{a[0]} {a[-2]} {a[-1]}" for a, _ in FLAG_CASES])
def test_bad_number_flag(argv, flag, capsys):
    line = assert_one_error(argv, capsys, f"argument {flag}: ")
    assert line.endswith(f"(bench {argv[0]} --help)")


# ---- plant, profile, DBC and fit files (items 4 to 7) ----------------------------------------

PLANT = str(BAD / "inverted_soc_window.yaml")
PLANT_READERS = {
    "simulate": ["simulate", S, "--vehicle", EL, "--plant", PLANT],
    "plant": ["plant", "--plant", PLANT, "--bus", "virtual:x", "--duration", "0.1"],
    "run": ["run", S, "--vehicle", EL, "--plant", PLANT, "--duration", "1", "--quiet"],
    "fit-battery": ["fit-battery", S, "--vehicle", EL, "--plant", PLANT],
    "sweep": ["sweep", S, "--vehicle", EL, "--plant", PLANT, "--out", "OUT"],
}


@pytest.mark.parametrize("command", sorted(PLANT_READERS))
def test_inverted_soc_window(command, capsys, tmp_path):
    argv = [str(tmp_path / "s.csv") if a == "OUT" else a for a in PLANT_READERS[command]]
    assert_one_error(argv, capsys, "inverted_soc_window_battery.yaml: battery soc_min = 0.9 must be below soc_max")
    assert not (tmp_path / "s.csv").exists()


def test_binary_battery_fit(capsys):
    f = BAD / "battery_fit_binary.yaml"
    assert_one_error(
        ["simulate", S, "--vehicle", EL, "--plant", "c30_electric", "--battery-fit", f], capsys, f"{f}: cannot read"
    )


PROFILE_READERS = {
    "forces": ["forces", S, "--vehicle", "PROFILE"],
    "simulate": ["simulate", S, "--vehicle", "PROFILE", "--plant", "c30_electric"],
    "fit-battery": ["fit-battery", S, "--vehicle", "PROFILE", "--plant", "c30_electric"],
    "estimate": ["estimate", "--vehicle", "PROFILE", "--bus", "virtual:x", "--duration", "0.1"],
    "run": ["run", S, "--vehicle", "PROFILE", "--plant", "c30_electric", "--duration", "1", "--quiet"],
    "dash": ["dash", "--from-log", S, "--vehicle", "PROFILE", "--duration", "0.1", "--ascii"],
    "sweep": ["sweep", S, "--vehicle", "PROFILE", "--plant", "c30_electric", "--out", "OUT"],
}
PROFILES = {
    "profile_duplicate_nested_key.yaml": ":12: key 'inertia_kgm2.wheels' given twice (first at line 10)",
    "profile_cycle_ms_negative.yaml": ":15: key 'signals.speed': cycle_ms -20 is not a period: give the message's "
    "cycle in ms, a number > 0 and <= 60000",
    "profile_binary_dbc.yaml": ":5: key 'dbc': ",
}


@pytest.mark.parametrize("command", sorted(PROFILE_READERS))
@pytest.mark.parametrize("case", sorted(PROFILES))
def test_bad_profile_in_every_reader(case, command, capsys, tmp_path):
    argv = [
        str(BAD / case) if a == "PROFILE" else str(tmp_path / "s.csv") if a == "OUT" else a
        for a in PROFILE_READERS[command]
    ]
    line = assert_one_error(argv, capsys, f"{case}{PROFILES[case]}")
    if case == "profile_binary_dbc.yaml":
        assert "\\x00\\x01\\x02\\x1b[2J\\x07" in line  # escaped, never printed raw


def test_binary_dbc_given_to_dash(capsys):
    f = BAD / "dbc_binary.dbc"
    line = assert_one_error(
        ["dash", "--dbc", f, "--bus", "virtual:x", "--duration", "0.1", "--ascii"], capsys, f"{f}: "
    )
    assert "\\x00\\x01\\x02\\x1b[2J\\x07" in line


# ---- outputs that cannot be written (item 4): refused before the work -------------------------


def test_synth_out_in_proc(capsys):
    assert_one_error(["synth", "--route", "city", "--vehicle", "diesel", "--out", "/proc/s.blf"], capsys, "/proc/s.blf")


def test_synth_thesis_in_proc(capsys):
    assert_one_error(["synth", "--thesis", "/proc/thesis"], capsys, "/proc/thesis")


def test_sweep_out_in_proc_fails_before_the_work(capsys, monkeypatch):
    from bench.orchestrate import sweep

    def never(*a, **k):
        raise AssertionError("the sweep started before its output was checked")

    monkeypatch.setattr(sweep, "build_grid", never)
    assert_one_error(
        ["sweep", S, "--vehicle", EL, "--plant", "c30_electric", "--out", "/proc/x.csv"], capsys, "/proc/x.csv"
    )


def test_sweep_records_a_bad_recording_as_an_error_row(tmp_path, capsys):
    """The sweep's documented policy for what its workers read: an error row with the one-line
    message naming file:line, exit 1."""
    import csv

    f = BAD / "candump_fd_no_flags.log"
    out = tmp_path / "s.csv"
    rc, err = bench(["sweep", f, "--vehicle", EL, "--plant", "c30_electric", "--out", out, "--no-progress"], capsys)
    assert rc == 1
    (row,) = list(csv.DictReader(out.open()))
    assert row["status"] == "error" and f"{f}:1: bad candump line" in row["error"]
    assert any(f"{f}:1:" in line for line in err)


# ---- implausible samples and time gaps (item 5, and item 4's year-long gap) ------------------
# tests/data/bad/make_bad_drives.py makes these from one short diesel drive; a few hundred lines
# of one engineer's block, kept together.

DI_NAME = "c30_diesel"
DRIVE_READERS = {
    "forces": ["forces", "REC", "--vehicle", DI_NAME],
    "simulate": ["simulate", "REC", "--vehicle", DI_NAME, "--plant", "c30_electric"],
    "run": ["run", "REC", "--vehicle", DI_NAME, "--plant", "c30_electric", "--duration", "1", "--quiet"],
}
DRIVE_ERRORS = {
    "speed_raw_max_stuck.blf": ": 30.0 % of the samples valid, under the profile's min_valid_share 50 % "
    "(speed: 2114 samples invalid (raw max))",
    "segments_too_short.blf": ": no stretch of the drive between gaps over 2 s (profile max_gap_s) has 10 samples "
    "of 0.01 s (2 stretches)",
}


@pytest.fixture(scope="module")
def clean_drive(tmp_path_factory) -> pathlib.Path:
    """The drive make_bad_drives.py damages, undamaged (its docstring's bench synth command)."""
    out = tmp_path_factory.mktemp("clean") / "base.blf"
    argv = ["synth", "--route", "city", "--vehicle", "diesel", "--seed", "3", "--max-distance-km", "0.4"]
    assert main([*argv, "--no-truth", "--out", str(out)]) == 0
    return out


def _forces_json(rec, tmp_path, capsys) -> dict:
    """``bench forces REC --json``'s entry for REC."""
    import json

    out = tmp_path / "f.json"
    rc, err = bench(["forces", rec, "--vehicle", DI_NAME, "--json", out], capsys)
    assert rc == 0, err
    (doc,) = json.loads(out.read_text()).values()
    return doc


@pytest.mark.parametrize("command", sorted(DRIVE_READERS))
@pytest.mark.parametrize("case", sorted(DRIVE_ERRORS))
def test_implausible_or_short_drive_in_every_offline_reader(case, command, capsys):
    argv = [str(BAD / case) if a == "REC" else a for a in DRIVE_READERS[command]]
    assert_one_error(argv, capsys, f"{BAD / case}{DRIVE_ERRORS[case]}")


def test_speed_at_raw_max_is_no_longer_valid(clean_drive, tmp_path, capsys):
    """The issue's case: VehSpd spiking to 655.35 km/h gave 5.6x the energy and "valid samples 100 %"."""
    clean = _forces_json(clean_drive, tmp_path, capsys)
    spiky = _forces_json(BAD / "speed_raw_max_spikes.blf", tmp_path, capsys)
    assert clean["valid_pct"] == pytest.approx(100.0, abs=0.1) and clean["invalid_samples"] == {}
    assert spiky["invalid_samples"] == {"speed": {"raw_max": 302}}
    assert spiky["valid_pct"] == pytest.approx(90.0, abs=1.0)
    # E sums the valid samples: the spikes take their 10 % out, and add nothing
    assert spiky["wheel_energy_kwh"] == pytest.approx(clean["wheel_energy_kwh"] * 0.9, rel=0.05)
    assert spiky["a_abs_mean_mps2"] == pytest.approx(clean["a_abs_mean_mps2"], rel=0.05)
    assert spiky["distance_m"] == pytest.approx(clean["distance_m"], rel=0.005)


@pytest.mark.parametrize(
    "case,line",
    [
        ("speed_raw_max_spikes.blf", "speed: 302 samples invalid (raw max)"),
        ("speed_step_accel.blf", "speed: 5 samples invalid (|a| > 14.71 m/s²)"),
        ("engine_speed_out_of_range.blf", "engine_speed: 50 samples invalid (outside DBC range)"),
    ],
)
def test_invalid_samples_reported_per_role(case, line, capsys):
    rc = main(["forces", str(BAD / case), "--vehicle", DI_NAME])
    cap = capsys.readouterr()
    assert rc == 0 and cap.err == ""
    assert f"{case}: {line}" in cap.out.splitlines()
    rc = main(["simulate", str(BAD / case), "--vehicle", DI_NAME, "--plant", "c30_electric"])
    assert rc == 0 and f"{case}: {line}" in capsys.readouterr().out.splitlines()


def test_a_frame_a_year_later_is_a_left_out_stretch(clean_drive, tmp_path, capsys):
    """Item 4: `bench forces` tried to allocate 22 GiB; now the year is a gap between segments."""
    clean = _forces_json(clean_drive, tmp_path, capsys)
    doc = _forces_json(BAD / "frame_one_year_later.blf", tmp_path, capsys)
    assert len(doc["segments"]) == 1 and len(doc["dropped_segments"]) == 1
    assert doc["dropped_segments"][0]["speed_samples"] == 1
    assert doc["duration_s"] == pytest.approx(clean["duration_s"])
    rc = main(["forces", str(BAD / "frame_one_year_later.blf"), "--vehicle", DI_NAME])
    out = capsys.readouterr().out.splitlines()
    assert rc == 0
    assert "frame_one_year_later.blf: 1 segment between gaps over 2 s:" in out
    assert any(
        x.startswith("  left out: from log time ") and "1 speed sample (1 sample of 0.01 s, under 10)" in x for x in out
    )


def test_a_ten_minute_gap_gives_two_segments_whose_sums_are_the_drive(clean_drive, tmp_path, capsys):
    clean = _forces_json(clean_drive, tmp_path, capsys)
    doc = _forces_json(BAD / "gap_ten_minutes.blf", tmp_path, capsys)
    seg = doc["segments"]
    assert len(seg) == 2 and seg[1]["gap_before_s"] == pytest.approx(600.0, abs=0.05)
    assert sum(s["wheel_energy_kwh"] for s in seg) == pytest.approx(doc["wheel_energy_kwh"], rel=1e-3)
    assert doc["wheel_energy_kwh"] == pytest.approx(clean["wheel_energy_kwh"], rel=0.05)
    assert doc["distance_m"] == pytest.approx(clean["distance_m"], rel=0.01)


@pytest.mark.parametrize(
    "argv,flag",
    [
        (["forces", S, "--vehicle", EL, "--dt", "nan"], "--dt"),
        (["forces", S, "--vehicle", EL, "--cutoff", "inf"], "--cutoff"),
        (["forces", S, "--vehicle", EL, "--cutoff", "-1"], "--cutoff"),
        (["simulate", S, "--vehicle", EL, "--plant", "c30_electric", "--dt", "nan"], "--dt"),
        (["simulate", S, "--vehicle", EL, "--plant", "c30_electric", "--dt", "0"], "--dt"),
    ],
    ids=lambda x: " ".join(x) if isinstance(x, list) else x,
)
def test_bad_grid_flag(argv, flag, capsys):
    line = assert_one_error(argv, capsys, f"argument {flag}: ")
    assert line.endswith(f"(bench {argv[0]} --help)")


def test_a_grid_finer_than_a_millisecond_is_refused(capsys):
    # the offline grid's own bound (1 ms), inside --dt's bound for every command (0.5 ms, at parse time)
    assert_one_error(["forces", S, "--vehicle", EL, "--dt", "0.0007"], capsys, "dt_s must be within [0.001, 1] s")
    assert_one_error(["forces", S, "--vehicle", EL, "--dt", "1e-9"], capsys, "--dt: expected a number in [0.0005, 1] s")


def test_a_value_table_sna_code_is_invalid(capsys):
    """VehSpd at raw 0xFFFE, named "SNA" in the DBC's value table; without the table the same
    spikes are speed steps beyond 1.5 g."""
    rec = str(BAD / "speed_sna_code.blf")
    for vehicle, line in (
        (str(BAD / "profile_speed_sna.yaml"), "speed: 302 samples invalid (invalid value)"),
        (DI_NAME, "speed: 302 samples invalid (|a| > 14.71 m/s²)"),
    ):
        assert main(["forces", rec, "--vehicle", vehicle]) == 0
        assert f"speed_sna_code.blf: {line}" in capsys.readouterr().out.splitlines()
