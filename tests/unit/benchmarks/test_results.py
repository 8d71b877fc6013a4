"""benchmarks/_results.py (the result files) and benchmarks/render.py (docs/performance.md from them).

Behaviour on small synthetic result objects, not timing.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]
BENCHMARKS = ROOT / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

import _results  # noqa: E402
import render  # noqa: E402

SCRIPTS = sorted(p.stem for p in BENCHMARKS.glob("*.py") if not p.name.startswith("_") and p.stem != "render")


def _git(repo: pathlib.Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True, text=True).stdout


@pytest.fixture
def repo(tmp_path):
    """A git repository with one committed file."""
    r = tmp_path / "repo"
    r.mkdir()
    _git(r, "init", "-q")
    _git(r, "config", "user.email", "t@example.invalid")
    _git(r, "config", "user.name", "t")
    (r / "code.py").write_text("x = 1\n")
    _git(r, "add", "code.py")
    _git(r, "commit", "-q", "-m", "c")
    return r


# ----------------------------------------------------------------------------- the wrapper


def test_wrap_keeps_the_result_and_says_where_and_when(repo):
    result = {"encode_us": 2.5, "nested": {"a": [1, 2]}, "missing": None}
    started = _results.start_info()
    doc = _results.wrap(
        "frame_codec", result, started=started, argv=[str(repo / "benchmarks" / "x.py"), "--json"], root=repo
    )
    assert doc["result"] == result
    assert doc["name"] == "frame_codec" and doc["schema"] == _results.SCHEMA
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", doc["date"])
    assert doc["duration_s"] >= 0
    m = doc["machine"]
    assert {"platform", "machine", "python", "implementation", "cpu_count", "cpu_model"} <= set(m)
    assert m["python"] == "{}.{}.{}".format(*sys.version_info[:3])
    la = doc["load_average"]
    if hasattr(__import__("os"), "getloadavg"):
        assert len(la["start"]) == 3 and len(la["end"]) == 3
    assert doc["git"]["commit"] == _git(repo, "rev-parse", "HEAD").strip()
    assert doc["git"]["dirty"] is False
    assert doc["command"] == "python benchmarks/x.py --json"
    json.dumps(doc)  # serialisable as it stands


def test_dirty_counts_code_not_the_results_or_the_page(repo):
    (repo / "benchmarks" / "results").mkdir(parents=True)
    (repo / "docs").mkdir()
    for rel in ("benchmarks/results/a.json", "docs/performance.md"):
        (repo / rel).write_text("{}\n")
        _git(repo, "add", rel)
    _git(repo, "commit", "-q", "-m", "outputs")
    (repo / "benchmarks/results/a.json").write_text('{"new": 1}\n')
    (repo / "docs/performance.md").write_text("changed\n")
    (repo / "untracked.py").write_text("")
    assert _results.git_info(repo)["dirty"] is False
    (repo / "code.py").write_text("x = 2\n")
    g = _results.git_info(repo)
    assert g["dirty"] is True and g["dirty_files"] == ["code.py"]


def test_no_git_no_commit(tmp_path):
    g = _results.git_info(tmp_path)
    assert g["commit"] is None and g["dirty"] is None


def test_command_line_quotes_and_keeps_a_script_outside_the_repo(tmp_path):
    assert (
        _results.command_line([str(ROOT / "benchmarks" / "a.py"), "--x", "two words"], ROOT)
        == "python benchmarks/a.py --x 'two words'"
    )
    assert _results.command_line(["/elsewhere/b.py"], ROOT) == "python /elsewhere/b.py"


def _parser(name="demo", argv=()):
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    rf = _results.Results(name, ap, list(argv))
    return ap, rf


def test_save_writes_the_wrapped_result_to_results_dir(tmp_path, capsys):
    ap, rf = _parser(argv=["--json", "--results-dir", str(tmp_path)])
    args = ap.parse_args(["--json", "--results-dir", str(tmp_path)])
    path = rf.save({"x": 1.5}, args)
    assert path == tmp_path / "demo.json"
    doc = json.loads(path.read_text())
    assert doc["result"] == {"x": 1.5} and doc["name"] == "demo"
    assert doc["command"].endswith("--json --results-dir " + str(tmp_path))
    out, err = capsys.readouterr()
    assert out == "" and str(path) in err  # stdout stays the benchmark's own
    assert _results.read_result("demo", tmp_path) == doc


def test_save_overwrites_the_newest_result(tmp_path):
    ap, rf = _parser()
    args = ap.parse_args(["--results-dir", str(tmp_path)])
    rf.save({"run": 1}, args)
    rf.save({"run": 2}, args)
    assert _results.read_result("demo", tmp_path)["result"] == {"run": 2}
    assert [p.name for p in tmp_path.iterdir()] == ["demo.json"]  # no temporary file left


def test_no_save_writes_nothing(tmp_path):
    ap, rf = _parser()
    args = ap.parse_args(["--no-save", "--results-dir", str(tmp_path)])
    assert rf.save({"x": 1}, args) is None
    assert list(tmp_path.iterdir()) == []
    assert _results.read_result("demo", tmp_path) is None


@pytest.mark.parametrize("name", SCRIPTS)
def test_every_benchmark_starts(name):
    """Its imports resolve (bench's modules and the test helpers it borrows) and it parses flags."""
    r = subprocess.run(
        [sys.executable, str(BENCHMARKS / f"{name}.py"), "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "--json" in r.stdout


def test_every_benchmark_saves_its_result():
    assert len(SCRIPTS) >= 10
    for name in SCRIPTS:
        src = (BENCHMARKS / f"{name}.py").read_text()
        assert f'Results("{name}", ap' in src, name
        assert "result_file.save(" in src, name


def test_a_real_benchmark_writes_its_file_and_prints_the_same_object(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            str(BENCHMARKS / "frame_codec.py"),
            "--frames",
            "50",
            "--repeat",
            "1",
            "--json",
            "--results-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    printed = json.loads(r.stdout)
    doc = json.loads((tmp_path / "frame_codec.json").read_text())
    assert doc["result"] == printed and doc["name"] == "frame_codec"
    assert doc["command"] == f"python benchmarks/frame_codec.py --frames 50 --repeat 1 --json --results-dir {tmp_path}"


# ----------------------------------------------------------------------------- the renderer


def _doc(name: str, result: dict, **over) -> dict:
    doc = {
        "schema": 1,
        "name": name,
        "date": "2031-02-03T04:05:06Z",
        "duration_s": 12.0,
        "machine": {
            "platform": "Linux-test-x86_64",
            "machine": "x86_64",
            "python": "3.99.1",
            "implementation": "CPython",
            "cpu_count": 7,
            "cpu_model": "Test CPU 9000",
        },
        "load_average": {"start": [1.25, 0.5, 0.25], "end": [3.5, 1.0, 0.75]},
        "git": {"commit": "0123456789abcdef0123456789abcdef01234567", "dirty": False, "dirty_files": []},
        "command": f"python benchmarks/{name}.py --json",
        "env": {},
        "bench_package": "bench",
        "result": result,
    }
    doc.update(over)
    return doc


def _write(d: pathlib.Path, doc: dict) -> None:
    _results.write_result(d / f"{doc['name']}.json", doc)


def _section(text: str, name: str) -> str:
    start = text.index(f"(`benchmarks/{name}.py`)")
    nxt = text.find("\n## ", start)
    return text[start:] if nxt < 0 else text[start:nxt]


def test_every_benchmark_has_a_section_and_every_section_a_benchmark():
    assert sorted(b.name for b in render.BENCHES) == SCRIPTS


def test_missing_results_say_not_measured_and_nothing_else(tmp_path):
    text = render.render(tmp_path)
    for b in render.BENCHES:
        sec = _section(text, b.name)
        assert f"Not measured yet (run `python benchmarks/{b.name}.py`)." in sec
        assert "|" not in sec and "*Measured*" not in sec


def test_tables_and_stamp_come_from_the_file(tmp_path):
    _write(
        tmp_path,
        _doc(
            "frame_codec",
            {
                "encode_us": 2.75,
                "decode_us": 1.25,
                "cantools_encode_us": 11.0,
                "cantools_decode_us": 2.5,
                "can_message_us": 0.625,
                "encode_speedup": 4.0,
                "decode_speedup": 2.0,
                "frames": 12345,
                "repeat": 3,
                "loadavg_1min": 1.5,
            },
        ),
    )
    text = render.render(tmp_path)
    sec = _section(text, "frame_codec")
    assert "| encode (values → `can.Message`) | 2.75 | 11.00 | 4.0× |" in sec
    assert "| frames per timed run | 12,345 |" in sec
    assert "2031-02-03 04:05:06 UTC" in sec and "Test CPU 9000" in sec and "7 CPUs" in sec and "3.99.1" in sec
    assert "1.25 / 0.50 / 0.25 at the start, 3.50 / 1.00 / 0.75 at the end" in sec
    assert "`0123456789ab` (clean)" in sec and "`python benchmarks/frame_codec.py --json`" in sec
    assert "Not measured yet" in _section(text, "replay_timing")  # the others stay unmeasured


def test_dirty_tree_and_foreign_package_are_stated(tmp_path):
    _write(
        tmp_path,
        _doc(
            "dashboard_cost",
            {"feed_us_per_frame_bench": 7.5},
            git={"commit": "f" * 40, "dirty": True, "dirty_files": ["bench/x.py"]},
            bench_package="/elsewhere/bench",
            env={"REPLAY_TIMING_HOLD_US": "20"},
        ),
    )
    sec = _section(render.render(tmp_path), "dashboard_cost")
    assert "with uncommitted changes: `bench/x.py`" in sec
    assert "`/elsewhere/bench`" in sec and "`REPLAY_TIMING_HOLD_US=20`" in sec
    assert "| 7.5 |" in sec and "| – |" in sec  # a key the file lacks shows as a dash, not a figure


@pytest.mark.parametrize("bench", render.BENCHES, ids=lambda b: b.name)
def test_each_section_renders_a_sparse_result_without_inventing_figures(tmp_path, bench):
    _write(tmp_path, _doc(bench.name, {}))
    sec = _section(render.render(tmp_path), bench.name)
    assert "*Measured*" in sec and "does not have the fields" not in sec
    tables = "\n".join(line for line in sec.splitlines() if line.startswith("|"))
    cells = [c.strip() for line in tables.splitlines() for c in line.strip("|").split("|")]
    # no figure of a measurement: every cell with a digit is a label, a unit or a target, never a bare number
    assert not [c for c in cells if re.fullmatch(r"[−+]?[\d,]+(\.\d+)?", c)], bench.name


def test_a_result_of_another_shape_is_reported_not_rendered(tmp_path):
    _write(tmp_path, _doc("synth_speed", {"electric": "not a dict", "diesel": {"sim_s": "x"}}))
    _write(tmp_path, _doc("hil_faults", {"silence": {"by_ecu": "broken"}}))
    text = render.render(tmp_path)  # must not raise
    assert "does not have the fields this page reads" in _section(text, "hil_faults")
    assert "rerun `python benchmarks/hil_faults.py`" in _section(text, "hil_faults")


def test_realistic_results_render_their_figures(tmp_path):
    _write(
        tmp_path,
        _doc(
            "replay_timing",
            {
                "bench": {
                    "sent": 100,
                    "received": 100,
                    "lateness_us_p50": 2.5,
                    "lateness_us_p99": 150.0,
                    "lateness_us_max": 900.0,
                    "drift_ms": 0.001,
                    "max_fps": 45000.0,
                    "max_fps_cpu_us_per_frame": 15.0,
                    "peak_rss_mb": 150.0,
                    "late_over_1ms_pct": 0.1,
                    "p99_all_runs": [140.0, 150.0, 160.0],
                },
                "player": {
                    "sent": 100,
                    "received": 100,
                    "lateness_us_p50": 120.0,
                    "lateness_us_p99": 900.0,
                    "lateness_us_max": 4000.0,
                    "drift_ms": 0.01,
                    "max_fps": 44000.0,
                    "max_fps_cpu_us_per_frame": 15.5,
                    "peak_rss_mb": 151.0,
                    "late_over_1ms_pct": 0.2,
                    "p99_all_runs": [800.0, 900.0, 1000.0],
                },
                "meta": {
                    "recording_frames": 100,
                    "recording_s": 20.0,
                    "repeat": 3,
                    "bus": "virtual",
                    "spin_floor": {"default": {"spun_s": 2.4, "gaps_over_100us_per_s": 118.0}},
                },
            },
        ),
    )
    _write(
        tmp_path,
        _doc(
            "plant_accuracy",
            {"N": {"energy_err_pct": -1.08, "dsoc_err_pct": -3.5, "speed_rms_kmh": 0.06}, "S1": {"speed_rms_kmh": 0.7}},
        ),
    )
    text = render.render(tmp_path)
    rt = _section(text, "replay_timing")
    assert "| lateness p99 [µs] | 150.0 | 900.0 |" in rt
    assert "| lateness p99 of each run [µs] | 140 · 150 · 160 | 800 · 900 · 1,000 |" in rt
    assert "| lateness p99: player / bench, default priority | ≥ 5 | 6.00 | **met** |" in rt
    assert "| gaps > 100 µs per second | 118.0 |" in rt
    pa = _section(text, "plant_accuracy")
    assert "| N: battery energy | within ±2 % | −1.08 | **met** |" in pa
    assert "| N: ΔSOC | within ±3 % | −3.50 | **not met** |" in pa
    assert "| S1: speed RMS | < 0.5 km/h | 0.700 | **not met** |" in pa


def test_prose_has_no_figures():
    texts = [render.HEADER] + [b.prose for b in render.BENCHES] + [b.title for b in render.BENCHES]
    for t in texts:
        outside_code = re.sub(r"`[^`]*`", "", t)
        outside_comment = re.sub(r"<!--.*?-->", "", outside_code, flags=re.S)
        assert not re.search(r"\d", outside_comment), t[:60]


def test_render_is_deterministic_and_check_compares(tmp_path):
    res = tmp_path / "results"
    _write(res, _doc("frame_codec", {"encode_us": 3.0}))
    out = tmp_path / "docs" / "performance.md"
    assert render.main(["--check", "--results-dir", str(res), "--out", str(out)]) == 1  # no page yet
    assert render.main(["--results-dir", str(res), "--out", str(out)]) == 0
    assert out.read_text() == render.render(res) == render.render(res)
    assert render.main(["--check", "--results-dir", str(res), "--out", str(out)]) == 0
    _write(res, _doc("frame_codec", {"encode_us": 3.5}))  # a new result, the page not rendered again
    assert render.main(["--check", "--results-dir", str(res), "--out", str(out)]) == 1
    out.write_text(render.render(res) + "hand edit\n")
    assert render.main(["--check", "--results-dir", str(res), "--out", str(out)]) == 1


def test_the_committed_page_is_what_the_committed_results_render():
    assert render.main(["--check"]) == 0, "run: python benchmarks/render.py"
