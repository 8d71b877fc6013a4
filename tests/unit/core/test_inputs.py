"""bench.core.inputs: what every reader checks before and after it parses an input file."""

from __future__ import annotations

import os
import socket

import pytest
import yaml

from bench.core.inputs import MAX_YAML_DEPTH, MAX_YAML_VALUES, not_a_regular_file, yaml_shape_problem


def test_regular_file_and_missing_path_pass(tmp_path):
    f = tmp_path / "a.yaml"
    f.write_text("a: 1\n")
    assert not_a_regular_file(f) is None
    assert not_a_regular_file(tmp_path / "missing.yaml") is None  # the caller's open says so


def test_what_is_no_regular_file(tmp_path):
    os.mkfifo(tmp_path / "fifo")
    assert not_a_regular_file(tmp_path / "fifo") == "is a FIFO (named pipe), not a regular file"
    assert not_a_regular_file(tmp_path) == "is a directory, not a regular file"
    assert not_a_regular_file("/dev/null") == "is a character device, not a regular file"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(tmp_path / "sock"))
        assert not_a_regular_file(tmp_path / "sock") == "is a socket, not a regular file"


def test_symlink_to_a_fifo_is_refused(tmp_path):
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "drive.blf").symlink_to(tmp_path / "fifo")
    assert not_a_regular_file(tmp_path / "drive.blf") == "is a FIFO (named pipe), not a regular file"


BOMB = "".join(
    ["l0: &l0 [x, x, x, x, x, x, x, x, x, x]\n"]
    + [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 10)}]\n" for i in range(1, 9)]
)


@pytest.mark.parametrize("load", [yaml.safe_load, lambda t: yaml.compose(t, Loader=yaml.SafeLoader)])
def test_shape_of_loaded_and_composed_documents(load):
    assert yaml_shape_problem(load("a: [1, 2, {b: 3}]\nc: &x [1]\nd: *x\n")) is None  # an alias as such is fine
    assert yaml_shape_problem(load(BOMB)) == f"invalid YAML (aliases expand it to more than {MAX_YAML_VALUES:,} values)"
    assert yaml_shape_problem(load("a: &a [1, *a]\n")) == "invalid YAML (an alias refers to a value that contains it)"
    deep = "a: " + "[" * (MAX_YAML_DEPTH + 1) + "]" * (MAX_YAML_DEPTH + 1)
    assert yaml_shape_problem(load(deep)) == f"invalid YAML (nested more than {MAX_YAML_DEPTH} levels deep)"
    ok_deep = "a: " + "[" * (MAX_YAML_DEPTH - 2) + "]" * (MAX_YAML_DEPTH - 2)
    assert yaml_shape_problem(load(ok_deep)) is None


def test_shared_values_are_counted_once_per_use():
    """A value used twice through an alias counts twice (what a walker sees), not once."""
    three = yaml.safe_load("a: &a [1, 2, 3]\nb: [*a, *a]\n")
    assert yaml_shape_problem(three) is None
    n = MAX_YAML_VALUES // 4
    big = {"a": list(range(n)), "b": None}
    big["b"] = [big["a"]] * 4  # 4 uses of n values: over the limit only as an expanded tree
    assert yaml_shape_problem(big) is not None


@pytest.mark.parametrize(
    "text,what",
    [
        ("a: " + "9" * 5000 + "\n", "Exceeds the limit (4300 digits)"),
        ("a: 2026-02-30\n", "day is out of range for month"),
    ],
)
def test_a_value_yaml_cannot_build_is_one_line(text, what, tmp_path):
    """PyYAML parses these and then fails building them with a ValueError: one line per loader."""
    from bench.codec.profile import load_profile
    from bench.core.errors import BenchError
    from bench.hil.session_file import load_session
    from bench.plant.component_file import ComponentFile
    from bench.plant.params import read_yaml

    f = tmp_path / "x.yaml"
    f.write_text(text)
    for load in (load_profile, load_session, lambda p: ComponentFile(p, "motor"), lambda p: read_yaml(p, "plant file")):
        with pytest.raises(BenchError) as ei:
            load(f)
        msg = str(ei.value)
        assert msg.startswith(f"{f}: invalid YAML (a value it cannot read: ") and what in msg and "\n" not in msg


def test_one_line_errors_keeps_the_class_and_escapes():
    from bench.core.errors import ParameterError
    from bench.core.inputs import one_line_errors

    @one_line_errors
    def load(text: str) -> None:
        raise ParameterError(text)

    with pytest.raises(ParameterError) as ei:
        load("f.yaml: unknown key '\x00'\n  (known: a)")
    assert str(ei.value) == "f.yaml: unknown key '\\x00' (known: a)"
    with pytest.raises(ParameterError, match=r"^f\.yaml: fine$"):
        load("f.yaml: fine")
