"""The shared flags: one type each, the command's own default where the meaning differs."""

from __future__ import annotations

import argparse
import math

import pytest

from bench.cli import build_parser
from bench.cli.options import loop_count, positive_seconds, real_time_speed, speed_factor


def test_speed_types():
    assert speed_factor("max") == math.inf and speed_factor("2.5") == 2.5
    assert real_time_speed("10") == 10.0
    for bad in ("0", "-1", "nan", "inf"):
        with pytest.raises(argparse.ArgumentTypeError):
            real_time_speed(bad)
    with pytest.raises(argparse.ArgumentTypeError, match="'max' is not a number"):
        real_time_speed("max")
    with pytest.raises(argparse.ArgumentTypeError, match="positive number or 'max'"):
        speed_factor("0")


def test_duration_and_loop_types():
    assert positive_seconds("1.5") == 1.5 and loop_count("0") == 0
    for bad in ("0", "-2", "x"):
        with pytest.raises(argparse.ArgumentTypeError):
            positive_seconds(bad)
    with pytest.raises(argparse.ArgumentTypeError, match="0 = forever"):
        loop_count("-1")


def _parse(*argv):
    return build_parser(argv[0]).parse_args(list(argv))


def test_each_command_keeps_its_defaults():
    assert _parse("estimate", "--vehicle", "c30_electric").cutoff == 2.0  # causal, real time
    assert _parse("forces", "x.blf", "--vehicle", "c30_electric").cutoff == 1.0  # zero-phase, offline
    assert _parse("plant", "--plant", "c30_electric").dt is None  # the session's, else 0.01
    assert _parse("simulate", "x.blf", "--vehicle", "v", "--plant", "p").dt == 0.01
    assert _parse("replay", "x.blf", "--speed", "max").speed == math.inf
    assert _parse("run", "--vehicle", "v", "--plant", "p").speed == 1.0


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--vehicle", "v", "--plant", "p", "--speed", "max"],
        ["dash", "--speed", "max"],
        ["record", "out.blf", "--duration", "0"],
    ],
)
def test_real_time_commands_refuse_what_they_cannot_do(argv, capsys):
    with pytest.raises(SystemExit) as e:
        _parse(*argv)
    assert e.value.code == 2


def test_number_types_refuse_nan_and_out_of_range():
    from bench.cli.options import finite_number, unit_fraction

    assert finite_number("-400") == -400.0 and unit_fraction("0") == 0.0 and unit_fraction("1") == 1.0
    for bad, msg in (("nan", "must be a finite number"), ("inf", "must be a finite number"), ("x", "is not a number")):
        with pytest.raises(argparse.ArgumentTypeError, match=msg):
            finite_number(bad)
    for bad, msg in (("nan", "must be a finite number"), ("-0.5", r"must be in \[0, 1\]"), ("1.01", r"\[0, 1\]")):
        with pytest.raises(argparse.ArgumentTypeError, match=msg):
            unit_fraction(bad)


@pytest.mark.parametrize(
    "argv,line",
    [
        (
            ["simulate", "r.blf", "--vehicle", "v", "--plant", "p", "--soc-initial", "nan"],
            "error: bench simulate: argument --soc-initial: 'nan': must be a finite number (bench simulate --help)",
        ),
        (
            ["plant", "--plant", "p", "--soc-initial", "-0.5"],
            "error: bench plant: argument --soc-initial: '-0.5': must be in [0, 1] (bench plant --help)",
        ),
        (
            ["forces", "r.blf", "--vehicle", "v", "--mass-compensate", "nan"],
            "error: bench forces: argument --mass-compensate: 'nan': must be a finite number (bench forces --help)",
        ),
        (["nosuch"], None),
    ],
)
def test_a_bad_flag_is_one_error_line_without_usage(argv, line, capsys):
    from bench.cli import main

    with pytest.raises(SystemExit) as ei:
        main(argv)
    assert ei.value.code == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("error: bench") and err[0].endswith("--help)"), err
    if line:
        assert err[0] == line
