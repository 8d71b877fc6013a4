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
