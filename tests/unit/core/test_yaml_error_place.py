"""bench.core.errors.yaml_error_place: any PyYAML error as one printable line naming the place."""

from __future__ import annotations

import pytest
import yaml

from bench.core.errors import yaml_error_place


def _error(text: str) -> yaml.YAMLError:
    with pytest.raises(yaml.YAMLError) as ei:
        yaml.safe_load(text)
    return ei.value


def test_a_character_yaml_refuses_is_named_by_code_and_offset():
    """PyYAML's reader error (a NUL or ESC byte) has no line mark and a two-line message."""
    assert yaml_error_place("f.yaml", _error("\x00a: 1")) == (
        "f.yaml: invalid YAML (unacceptable character #x0000 at character 0: special characters are not allowed)"
    )
    line = yaml_error_place("f.yaml", _error("a: b\x1b"))
    assert (
        line
        == "f.yaml: invalid YAML (unacceptable character #x001b at character 4: special characters are not allowed)"
    )


def test_a_syntax_error_names_the_line():
    assert (
        yaml_error_place("f.yaml", _error("a: 1\nb: [1\n"))
        == "f.yaml:3: invalid YAML (expected ',' or ']', but got '<stream end>')"
    )
