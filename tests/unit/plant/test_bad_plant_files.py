"""Plant, component and battery-fit files of issue 15 (items 4, 5): tests/data/bad/<case>."""

from __future__ import annotations

import pathlib

import pytest

from bench.core.errors import ParameterError
from bench.plant.battery_fit import load_fit
from bench.plant.component_file import ComponentFile
from bench.plant.params import load_plant
from plant_files import copy_plant

BAD = pathlib.Path(__file__).resolve().parents[2] / "data" / "bad"


def test_inverted_soc_window_names_the_file_and_keys():
    with pytest.raises(ParameterError) as ei:
        load_plant(BAD / "inverted_soc_window.yaml")
    assert str(ei.value) == (
        f"{BAD / 'inverted_soc_window_battery.yaml'}: battery soc_min = 0.9 must be below soc_max = 0.1 "
        "(the usable SOC window)"
    )


def test_equal_soc_limits_are_refused_too(tmp_path):
    def same(doc):
        doc["scalars"]["soc_min"] = doc["scalars"]["soc_max"] = 0.5

    with pytest.raises(ParameterError, match=r"soc_min = 0.5 must be below soc_max = 0.5"):
        load_plant(copy_plant(tmp_path, {"enerdel_24kwh_battery.yaml": same}))


def test_binary_battery_fit_is_one_line():
    p = BAD / "battery_fit_binary.yaml"
    with pytest.raises(ParameterError) as ei:
        load_fit(p)
    assert str(ei.value) == f"{p}: cannot read battery fit (not a text file: a YAML file is UTF-8 text)"


def test_binary_component_file_is_one_line():
    p = BAD / "battery_fit_binary.yaml"
    with pytest.raises(ParameterError) as ei:
        ComponentFile(p, "battery")
    assert str(ei.value) == f"{p}: cannot read component file (not a text file: YAML is UTF-8 text)"
