"""bench.orchestrate.sweep: the grid, keys, local pool, failure isolation, resume, tables, interrupt."""

from __future__ import annotations

import os
import shutil

import pytest

import sweep_sim
from bench.core.errors import BenchError, ParameterError, ProfileError, RecordingError
from bench.orchestrate import sweep
from bench.orchestrate.sweep import runner
from sweep_inputs import grid, read_rows, write_blf

# --------------------------------------------------------------------------- grid and keys


def test_parse_set_types_values_and_rejects_bad_specs():
    assert sweep.parse_set("motor.torque_scale=0.8,1,true,abc") == ("motor.torque_scale", [0.8, 1, True, "abc"])
    for bad in ["motor.torque_scale", "=1,2", "k=", "k=1,,2", "k=1,1.0x,1"]:
        if bad == "k=1,1.0x,1":
            with pytest.raises(ParameterError, match="given twice"):
                sweep.parse_set(bad)
        else:
            with pytest.raises(ParameterError, match="--set"):
                sweep.parse_set(bad)
    with pytest.raises(ParameterError, match="given twice"):
        sweep.parse_sets(["a=1", "a=2"])


def test_grid_is_the_cartesian_product_in_argument_order(inputs):
    combos = grid(inputs, sets=("motor.torque_scale=0.8,1.0,1.2", "battery.temp_c=10,25"))
    assert len(combos) == 3 * 2 * 3 * 2
    assert len({c.key for c in combos}) == len(combos)
    first = combos[0]
    assert first.recording.path.name == "d0.blf" and first.plant.path.name == "a.yaml"
    assert first.overrides == (("motor.torque_scale", 0.8), ("battery.temp_c", 10))
    assert first.inputs()["set.battery.temp_c"] == 10
    # the same recording given twice is one combination
    assert len(sweep.build_grid([inputs["recs"][0]] * 2, str(inputs["vehicle"]), inputs["plants"][:1])) == 1


def test_key_follows_contents_not_paths(inputs, tmp_path):
    k1 = [c.key for c in grid(inputs)]
    assert [c.key for c in grid(inputs)] == k1  # stable
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    copy = shutil.copy(inputs["recs"][0], moved / "renamed.blf")
    assert grid(inputs, recs=[copy])[0].key == k1[0]
    write_blf(inputs["recs"][0], n=101)  # content changed → new key
    assert grid(inputs)[0].key != k1[0]


def test_plant_digest_covers_the_tables_it_references(inputs):
    b = sweep.file_ref(inputs["plants"][1], what="plant")
    assert [f.name for f in b.files] == ["b.yaml", "gain.txt"]
    (inputs["dir"] / "tables" / "gain.txt").write_text("2.0\n")
    assert sweep.file_ref(inputs["plants"][1], what="plant").digest != b.digest


def test_missing_inputs_name_the_file(inputs, tmp_path):
    with pytest.raises(RecordingError, match="nope.blf: recording not found"):
        sweep.build_grid([tmp_path / "nope.blf"], str(inputs["vehicle"]), inputs["plants"])
    with pytest.raises(ParameterError, match="x.yaml: plant not found"):
        sweep.build_grid(inputs["recs"], str(inputs["vehicle"]), [tmp_path / "x.yaml"])
    with pytest.raises(ProfileError, match="p.yaml: vehicle profile not found"):
        sweep.build_grid(inputs["recs"], str(tmp_path / "p.yaml"), inputs["plants"])


def test_vehicle_patterns_pick_a_profile_per_recording(inputs, tmp_path):
    other = tmp_path / "diesel.yaml"
    other.write_text("name: v70\n")
    combos = sweep.build_grid(inputs["recs"], [f"d1*={other}", str(inputs["vehicle"])], inputs["plants"][:1])
    assert [c.vehicle.path.name for c in combos] == ["profile.yaml", "diesel.yaml", "profile.yaml"]
    with pytest.raises(ProfileError, match="d0.blf: no --vehicle"):
        sweep.build_grid(inputs["recs"], [f"d1*={other}"], inputs["plants"][:1])


# --------------------------------------------------------------------------- running


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_local_pool_two_workers_writes_every_figure(inputs, tmp_path, suffix):
    out = tmp_path / f"results{suffix}"
    combos = grid(inputs)
    report = sweep.run_sweep(combos, out, workers=2, simulate=sweep_sim.simulate, progress=False)
    assert (report.total, report.ok, report.errors, report.skipped) == (12, 12, 0, 0)
    rows = read_rows(out)
    assert len(rows) == 12 and {r["status"] for r in rows} == {"ok"}
    assert len({r["worker"] for r in rows}) >= 1
    by_key = {r["key"]: r for r in rows}
    for c in combos:
        r = by_key[c.key]
        expected = sweep_sim.simulate(c.recording.path, c.vehicle.path, c.plant.path, dict(c.overrides))
        assert float(r["energy_wh"]) == pytest.approx(expected["energy_wh"], rel=1e-12)
        assert float(r["losses.motor_wh"]) == pytest.approx(expected["losses"]["motor_wh"], rel=1e-12)
        assert float(r["set.motor.torque_scale"]) == dict(c.overrides)["motor.torque_scale"]
        assert r["recording"] == str(c.recording.path) and r["plant_sha256"] == c.plant.digest
    header = list(rows[0])
    assert header[:9] == list(sweep.INPUT_COLUMNS) and header[-len(sweep.RUN_COLUMNS) :] == list(sweep.RUN_COLUMNS)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_failed_combination_keeps_its_inputs_and_error(inputs, tmp_path):
    bad = tmp_path / "bad.blf"
    bad.write_bytes(b"LOGG" + os.urandom(300))
    combos = grid(inputs, recs=[inputs["recs"][0], bad, inputs["recs"][1]])
    out = tmp_path / "r.csv"
    report = sweep.run_sweep(combos, out, workers=2, simulate=sweep_sim.simulate, progress=False)
    assert (report.ok, report.errors) == (8, 4)
    rows = read_rows(out)
    failed = [r for r in rows if r["status"] == "error"]
    assert len(failed) == 4 and all(r["recording"] == str(bad.resolve()) for r in failed)
    assert all(r["error"].startswith("RecordingError: ") and f"{bad.resolve()}: " in r["error"] for r in failed)
    assert all(r["energy_wh"] is None for r in failed)
    assert all(r["set.motor.torque_scale"] is not None and r["plant"] for r in failed)


@pytest.mark.parametrize("workers", [1, 2])  # 1: units of two tasks, 2: of one
def test_a_worker_that_dies_fails_only_its_own_combination(inputs, tmp_path, workers):
    combos = grid(inputs, sets=("test.crash=false,true",), recs=inputs["recs"][:1])
    out = tmp_path / "r.parquet"
    report = sweep.run_sweep(combos, out, workers=workers, simulate=sweep_sim.simulate, progress=False)
    rows = read_rows(out)
    assert len(rows) == 4
    died = [r for r in rows if r["status"] == "error"]
    assert {r["set.test.crash"] for r in died} == {True} and len(died) == 2
    assert all("worker process died" in r["error"] for r in died)
    assert all(r["status"] == "ok" for r in rows if r["set.test.crash"] is False)
    assert report.ok == 2


def test_resume_skips_ok_rows_and_reruns_errors(inputs, tmp_path):
    out = tmp_path / "r.parquet"
    (inputs["dir"] / "marker" / "FAIL").write_text("")  # plant a.yaml fails this time
    first = sweep.run_sweep(
        grid(inputs, recs=inputs["recs"][:2]), out, workers=2, simulate=sweep_sim.simulate, progress=False
    )
    assert (first.ok, first.errors) == (4, 4)
    before = {r["key"]: r for r in read_rows(out)}
    (inputs["dir"] / "marker" / "FAIL").unlink()
    second = sweep.run_sweep(grid(inputs), out, workers=2, simulate=sweep_sim.simulate, progress=False)
    assert (second.total, second.skipped, second.ok, second.errors) == (12, 4, 8, 0)
    after = {r["key"]: r for r in read_rows(out)}
    assert len(after) == 12 and all(r["status"] == "ok" for r in after.values())
    for k, r in before.items():
        if r["status"] == "ok":  # untouched: same worker and timing as the first run
            assert after[k]["worker"] == r["worker"] and after[k]["elapsed_s"] == r["elapsed_s"]
    third = sweep.run_sweep(grid(inputs), out, workers=2, simulate=sweep_sim.simulate, progress=False)
    assert (third.skipped, third.ok) == (12, 0)
    fresh = sweep.run_sweep(
        grid(inputs, recs=inputs["recs"][:1]), out, workers=1, simulate=sweep_sim.simulate, resume=False, progress=False
    )
    assert fresh.ok == 4 and len(read_rows(out)) == 4


def test_rows_of_combinations_no_longer_asked_for_are_kept(inputs, tmp_path):
    out = tmp_path / "r.csv"
    sweep.run_sweep(grid(inputs, recs=inputs["recs"][:1]), out, workers=1, simulate=sweep_sim.simulate, progress=False)
    sweep.run_sweep(grid(inputs, recs=inputs["recs"][1:2]), out, workers=1, simulate=sweep_sim.simulate, progress=False)
    assert len(read_rows(out)) == 8


def test_interrupt_leaves_a_readable_table_with_every_finished_result(inputs, tmp_path, monkeypatch):
    combos = grid(inputs)
    real = sweep.execute_local

    def interrupted(tasks, workers, simulate=None, bundles=None):
        gen = real(tasks, workers, simulate, bundles)
        try:
            for i, item in enumerate(gen):
                if i == 3:
                    raise KeyboardInterrupt
                yield item
        finally:
            gen.close()

    monkeypatch.setattr(runner, "execute_local", interrupted)  # where run_sweep looks it up
    out = tmp_path / "r.parquet"
    report = sweep.run_sweep(combos, out, workers=2, simulate=sweep_sim.simulate, flush_every=100, progress=False)
    assert report.interrupted and report.ok == 3
    rows = read_rows(out)
    assert len(rows) == 3 and all(r["status"] == "ok" for r in rows)
    monkeypatch.setattr(runner, "execute_local", real)
    rest = sweep.run_sweep(combos, out, workers=2, simulate=sweep_sim.simulate, progress=False)
    assert (rest.skipped, rest.ok) == (3, 9)


def test_unreadable_or_foreign_table_is_one_clear_error(inputs, tmp_path):
    out = tmp_path / "r.parquet"
    out.write_bytes(b"not parquet")
    with pytest.raises(BenchError, match=r"r.parquet: cannot read the existing results table"):
        sweep.run_sweep(grid(inputs), out, workers=1, simulate=sweep_sim.simulate, progress=False)
    assert out.read_bytes() == b"not parquet"  # nothing lost
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(BenchError, match="not a sweep results table"):
        sweep.run_sweep(grid(inputs), other, workers=1, simulate=sweep_sim.simulate, progress=False)
    with pytest.raises(BenchError, match="must end in .parquet, .pq or .csv"):
        sweep.ResultTable(tmp_path / "r.xlsx")


def test_ship_files_materializes_a_bundle_with_its_layout(inputs, tmp_path, monkeypatch):
    monkeypatch.setenv("XEV_BENCH_SWEEP_CACHE", str(tmp_path / "cache"))
    ref = sweep.file_ref(inputs["plants"][1], what="plant")
    bundle = sweep.FileBundle.of(ref)
    assert set(bundle.files) == {"plants/b.yaml", "tables/gain.txt"}
    main = bundle.materialize()
    assert main == tmp_path / "cache" / ref.digest / "plants" / "b.yaml"
    assert (main.parent.parent / "tables" / "gain.txt").read_text() == "1.5\n"
    assert bundle.materialize() == main  # second time: already there
    evil = sweep.FileBundle("x" * 64, "a", {"../escape": b""})
    with pytest.raises(BenchError, match="leaves its bundle"):
        evil.materialize()


def test_ship_files_locally_runs_from_the_worker_copies(inputs, tmp_path):
    out = tmp_path / "r.csv"
    report = sweep.run_sweep(
        grid(inputs, recs=inputs["recs"][:1]),
        out,
        workers=2,
        ship_files=True,
        simulate=sweep_sim.simulate,
        progress=False,
    )
    assert report.ok == 4
    rows = read_rows(out)
    assert all("xev-bench-sweep" in r["recording_dir"] for r in rows)
    expected = sorted(
        sweep_sim.simulate(c.recording.path, c.vehicle.path, c.plant.path, dict(c.overrides))["energy_wh"]
        for c in grid(inputs, recs=inputs["recs"][:1])
    )
    assert sorted(float(r["energy_wh"]) for r in rows) == pytest.approx(expected, rel=1e-12)


def test_error_line_is_one_line_with_the_place():
    try:
        {}["missing"]
    except KeyError as exc:
        line = sweep.error_line(exc)
    assert line.startswith("KeyError: 'missing' (at test_sweep.py:") and "\n" not in line
    assert (
        sweep.error_line(RecordingError("a.blf: frame 3: truncated\n")) == "RecordingError: a.blf: frame 3: truncated"
    )


def test_set_values_naming_component_files_are_plant_inputs(inputs):
    alt = inputs["dir"] / "plants" / "alt_battery.yaml"
    alt.write_text("capacity: 1\n")
    combos = grid(inputs, sets=("components.battery=alt_battery.yaml,../tables/gain.txt",))
    a = combos[0].plant
    assert {f.name for f in a.files} == {"a.yaml", "alt_battery.yaml", "gain.txt"}
    before = {c.key for c in combos}
    alt.write_text("capacity: 2\n")
    assert not before & {c.key for c in grid(inputs, sets=("components.battery=alt_battery.yaml,../tables/gain.txt",))}


def test_simulation_options_are_inputs_and_reach_the_simulation(inputs, tmp_path):
    plain = grid(inputs, recs=inputs["recs"][:1])
    with_opt = sweep.build_grid(
        inputs["recs"][:1],
        str(inputs["vehicle"]),
        inputs["plants"],
        sweep.parse_sets(["motor.torque_scale=0.8,1.0"]),
        {"mass_compensate_kg": 500.0, "dt_s": None},
    )
    assert not {c.key for c in plain} & {c.key for c in with_opt}
    assert with_opt[0].options == (("mass_compensate_kg", 500.0),)
    # no options: the same keys as a grid built without the argument
    assert [
        c.key
        for c in sweep.build_grid(
            inputs["recs"][:1],
            str(inputs["vehicle"]),
            inputs["plants"],
            sweep.parse_sets(["motor.torque_scale=0.8,1.0"]),
            {"dt_s": None},
        )
    ] == [c.key for c in plain]
    with pytest.raises(ParameterError, match="unknown simulation option 'dt'"):
        sweep.build_grid(inputs["recs"][:1], str(inputs["vehicle"]), inputs["plants"], (), {"dt": 0.1})
    out = tmp_path / "r.csv"
    sweep.run_sweep(plain + with_opt, out, workers=1, simulate=sweep_sim.simulate, progress=False)
    rows = {r["key"]: r for r in read_rows(out)}
    for a, b in zip(plain, with_opt):
        assert rows[b.key]["opt.mass_compensate_kg"] == "500.0" and rows[a.key]["opt.mass_compensate_kg"] is None
        assert float(rows[b.key]["energy_wh"]) == pytest.approx(1.5 * float(rows[a.key]["energy_wh"]), rel=1e-12)


def test_units_group_a_drive_and_keep_workers_busy():
    def tasks(n_recs, n_var):
        return [
            sweep.Task(f"k{r}-{v}", f"r{r}", "v", "p", (), (), (f"r{r}", "v"))
            for r in range(n_recs)
            for v in range(n_var)
        ]

    units = sweep.plan_units(tasks(6, 2), 2)  # 12 tasks, at most 3 a unit: one unit per drive
    assert [[t.key for t in u] for u in units] == [[f"k{r}-0", f"k{r}-1"] for r in range(6)]
    units = sweep.plan_units(tasks(1, 100), 2)  # one drive, many variants: 4 units of 25
    assert [len(u) for u in units] == [25] * 4 and {t.recording for u in units for t in u} == {"r0"}
    assert [len(u) for u in sweep.plan_units(tasks(3, 1), 8)] == [1, 1, 1]
    assert sweep.plan_units([], 2) == []


def test_a_combination_over_its_timeout_gets_an_error_row_and_the_worker_goes_on(inputs, tmp_path):
    combos = grid(inputs, sets=("test.sleep_s=0,30",), recs=inputs["recs"][:1])
    out = tmp_path / "r.csv"
    report = sweep.run_sweep(combos, out, workers=1, simulate=sweep_sim.simulate, progress=False, timeout_s=1.0)
    assert (report.ok, report.errors) == (2, 2)
    rows = read_rows(out)
    slow = [r for r in rows if r["set.test.sleep_s"] == "30"]
    assert len(slow) == 2 and all(r["error"] == "CombinationTimeout: gave up after 1 s (--timeout)" for r in slow)
    assert len({r["worker"] for r in rows}) == 1  # the same worker process went on
