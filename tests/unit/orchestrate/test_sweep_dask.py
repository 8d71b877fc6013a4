"""bench.orchestrate.sweep on Dask: a LocalCluster with two worker processes on loopback."""

from __future__ import annotations

import sys

import pytest

import sweep_sim
from bench.core.errors import BenchError
from bench.orchestrate import sweep
from sweep_inputs import grid, read_rows

distributed = pytest.importorskip("dask.distributed")


@pytest.fixture(scope="module")
def scheduler():
    """Address of a two-worker LocalCluster (one thread each, separate processes, 127.0.0.1 only)."""
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        scheduler_port=0,
        dashboard_address="127.0.0.1:0",
    ) as cluster:
        yield cluster.scheduler_address


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_dask_two_workers_paths(inputs, tmp_path, scheduler, suffix):
    out = tmp_path / f"r{suffix}"
    combos = grid(inputs)
    report = sweep.run_sweep(combos, out, scheduler=scheduler, simulate=sweep_sim.simulate, progress=False)
    assert (report.ok, report.errors) == (12, 0)
    rows = read_rows(out)
    assert len(rows) == 12
    assert len({r["worker"] for r in rows}) == 2  # both workers took tasks
    by_key = {r["key"]: r for r in rows}
    for c in combos:
        expected = sweep_sim.simulate(c.recording.path, c.vehicle.path, c.plant.path, dict(c.overrides))
        assert float(by_key[c.key]["energy_wh"]) == pytest.approx(expected["energy_wh"], rel=1e-12)
        assert by_key[c.key]["recording_dir"] == str(c.recording.path.parent)
    again = sweep.run_sweep(combos, out, scheduler=scheduler, simulate=sweep_sim.simulate, progress=False)
    assert (again.skipped, again.ok) == (12, 0)


def test_dask_ship_files_and_failure_isolation(inputs, tmp_path, scheduler):
    bad = tmp_path / "bad.blf"
    bad.write_bytes(b"LOGG" + bytes(200))
    combos = grid(inputs, recs=[inputs["recs"][0], bad])
    out = tmp_path / "r.parquet"
    report = sweep.run_sweep(
        combos, out, scheduler=scheduler, ship_files=True, simulate=sweep_sim.simulate, progress=False
    )
    assert (report.ok, report.errors) == (4, 4)
    rows = read_rows(out)
    ok = [r for r in rows if r["status"] == "ok"]
    assert all("xev-bench-sweep" in r["recording_dir"] for r in ok)  # ran on the shipped copies
    # the plant b.yaml found its table ../tables/gain.txt in the shipped layout
    b = [r for r in ok if r["plant"].endswith("b.yaml")]
    c = next(c for c in combos if c.key == b[0]["key"])
    assert float(b[0]["energy_wh"]) == pytest.approx(
        sweep_sim.simulate(c.recording.path, c.vehicle.path, c.plant.path, dict(c.overrides))["energy_wh"]
    )
    failed = [r for r in rows if r["status"] == "error"]
    assert all(r["error"].startswith("RecordingError: ") and f"{bad.resolve()}: " in r["error"] for r in failed)


def test_unreachable_scheduler_is_one_clear_error(inputs, tmp_path):
    with pytest.raises(BenchError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        sweep.run_sweep(
            grid(inputs),
            tmp_path / "r.csv",
            scheduler="tcp://127.0.0.1:9",
            simulate=sweep_sim.simulate,
            progress=False,
            dask_timeout_s=1.0,
        )
    assert not (tmp_path / "r.csv").exists() or read_rows(tmp_path / "r.csv") == []


def test_missing_dask_names_the_extra(inputs, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(BenchError, match=r"pip install 'xev-bench\[dask\]'"):
        sweep.run_sweep(
            grid(inputs), tmp_path / "r.csv", scheduler="tcp://127.0.0.1:9", simulate=sweep_sim.simulate, progress=False
        )


@pytest.mark.slow
def test_cli_on_the_cluster_with_the_real_simulation(capsys, root, drives, tmp_path, scheduler):
    from bench.cli import main

    out = tmp_path / "r.csv"
    rc = main(
        [
            "sweep",
            str(drives / "e2.blf"),
            "--vehicle",
            str(root / "dbc/c30_electric.yaml"),
            "--plant",
            "c30_electric",
            "--set",
            "motor.torque_scale=0.8,1.0",
            "--scheduler",
            scheduler,
            "--ship-files",
            "--out",
            str(out),
        ]
    )
    stdout = capsys.readouterr().out
    assert rc == 0, stdout
    assert "2 run (2 ok, 0 failed)" in stdout
    rows = read_rows(out)
    assert {r["status"] for r in rows} == {"ok"}
    by_scale = {float(r["set.motor.torque_scale"]): r for r in rows}
    assert float(by_scale[0.8]["duration_s"]) == pytest.approx(20.0, abs=0.1)
    assert float(by_scale[0.8]["balance_err_pct"]) < 0.1
    assert by_scale[0.8]["e_batt_sim_kwh"] != by_scale[1.0]["e_batt_sim_kwh"]
