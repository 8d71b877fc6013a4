"""A wheel (a plain ``pip install .``) carries the databases, profiles, plants and sessions,
and the installed package finds them without the source tree."""

import os
import pathlib
import subprocess
import sys
import zipfile

import pytest

from bench.core.resources import NAMES, data_dir

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_checkout_uses_its_own_top_level_directories():
    for name in NAMES:
        assert data_dir(name) == ROOT / name
    with pytest.raises(ValueError, match="unknown data directory"):
        data_dir("recordings")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    r = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    (whl,) = out.glob("xev_bench-*.whl")
    return whl


@pytest.mark.slow
def test_wheel_ships_every_data_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = [p for name in NAMES for p in (ROOT / name).rglob("*") if p.is_file() and "__pycache__" not in p.parts]
    assert shipped
    missing = [str(p.relative_to(ROOT)) for p in shipped if "bench/" + p.relative_to(ROOT).as_posix() not in names]
    assert missing == []


@pytest.mark.slow
def test_installed_wheel_finds_its_data_without_the_checkout(wheel, tmp_path):
    site = tmp_path / "site"
    r = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    probe = (
        "import bench, bench.codec.frames, bench.plant.params as pp, bench.hil.session_file as ss\n"
        "from bench.core.resources import data_dir\n"
        "assert pathlib.Path(bench.__file__).is_relative_to(site), bench.__file__\n"
        "assert data_dir('dbc') == site / 'bench' / 'dbc'\n"
        "bench.codec.frames.BenchCodec()\n"
        "p = pp.load_plant('c30_electric')\n"
        "s = ss.load_session(data_dir('sessions') / 'bench_bms_hil.yaml')\n"
        "assert pathlib.Path(p.path).is_relative_to(site), p.path\n"
        "print(p.name, sorted(s.nodes))\n"
    )
    env = dict(os.environ, PYTHONPATH=str(site))
    r = subprocess.run(
        [sys.executable, "-c", f"import pathlib; site = pathlib.Path({str(site)!r})\n" + probe],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert "estimator" in r.stdout
