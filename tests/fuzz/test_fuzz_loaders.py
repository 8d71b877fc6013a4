"""Fuzz every YAML loader (issue 15): the shipped profiles, plants, component files and sessions
and a battery fit file, mutated (byte flips, truncations, lines dropped, repeated or inserted,
values replaced by huge, negative, non-numbers, other YAML types, tags, aliases, a YAML bomb),
each loaded in a worker bounded to 10 s and 1 GB (tests/fuzz/fuzz_harness.py), must load or
end as one bench error of one line. Each mutated file sits beside the original (in a copy of
the tree), so the files it names resolve as they would."""

from __future__ import annotations

import pathlib
import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fuzz_harness import Worker, check, mutated

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _profile(p: pathlib.Path) -> str:
    from bench.codec.profile import load_profile

    return load_profile(p).name


def _plant(p: pathlib.Path) -> str:
    from bench.plant.params import load_plant

    return load_plant(p).name


def _component(p: pathlib.Path) -> str:
    from bench.plant.component_file import ComponentFile

    m = re.search(rb"^component:\s*(\w+)", p.read_bytes(), re.M)
    kind = m.group(1).decode() if m else "motor"
    return str(sorted(ComponentFile(p, kind).doc))


def _session(p: pathlib.Path) -> str:
    from bench.hil.session_file import load_session

    return load_session(p).name


def _battery_fit(p: pathlib.Path) -> str:
    from bench.plant.battery_fit import load_fit

    return str(load_fit(p))


def _with_references(what: str, load):
    """``load``, after the output guard has looked for the files the input names (every command
    that writes does, before it loads its inputs): that walk must end too."""

    def target(p: pathlib.Path) -> str:
        from bench.core.outputs import input_files

        input_files(what, [p], references=True)
        return load(p)

    return target


#: loader -> (its target, the folder of the copied tree its inputs sit in, the seed files)
LOADERS = {
    "profile": (_with_references("vehicle profile", _profile), "dbc", sorted((ROOT / "dbc").glob("*.yaml"))),
    "plant": (_with_references("plant file", _plant), "plants", sorted((ROOT / "plants").glob("*.yaml"))),
    "component": (_component, "plants/components", sorted((ROOT / "plants" / "components").glob("*.yaml"))),
    "session": (_with_references("session file", _session), "sessions", sorted((ROOT / "sessions").glob("*.yaml"))),
    "battery fit": (_battery_fit, "fits", []),
}
FIT = b"format: xev-bench-battery-fit/1\nbattery:\n  r0_scale: 1.1\n  rc_r1_ratio: 0.5\n  rc_tau_s: 40.0\n"


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> pathlib.Path:
    """A copy of the repository's input folders (symlinks to the files), with room for the fuzzed file."""
    top = tmp_path_factory.mktemp("tree")
    for sub in ("dbc", "plants", "plants/components", "sessions"):
        (top / sub).mkdir(parents=True, exist_ok=True)
        for f in (ROOT / sub).iterdir():
            if f.is_file():
                (top / sub / f.name).symlink_to(f)
    (top / "recordings").symlink_to(ROOT / "recordings")
    (top / "fits").mkdir()
    (top / "out").mkdir()
    return top


@pytest.fixture(scope="module")
def worker():
    w = Worker({name: target for name, (target, _, _) in LOADERS.items()})
    yield w
    w.stop()


def _seeds(name: str) -> list[bytes]:
    files = LOADERS[name][2]
    return [f.read_bytes() for f in files] if files else [FIT]


@pytest.mark.parametrize("name", sorted(LOADERS))
def test_seeds_load(name, worker, tree):
    """Each seed loads as it is, so what the fuzzer finds comes from its mutation."""
    for i, blob in enumerate(_seeds(name)):
        assert check(worker, name, blob, tree / LOADERS[name][1] / f"seed{i}.yaml").kind == "ok"


def _fuzz(name: str):
    @given(data=st.data())
    def test(data, worker, tree):
        blob = data.draw(mutated(_seeds(name), "yaml"), label="input")
        check(worker, name, blob, tree / LOADERS[name][1] / "fuzz.yaml")

    test.__name__ = f"test_fuzz_{name.replace(' ', '_')}"
    return test


test_fuzz_profile = _fuzz("profile")
test_fuzz_plant = _fuzz("plant")
test_fuzz_component = _fuzz("component")
test_fuzz_session = _fuzz("session")
test_fuzz_battery_fit = _fuzz("battery fit")
