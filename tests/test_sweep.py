"""`daejnea sweep`: the spec, the runs, the table on a 2-worker Dask LocalCluster, resuming, a killed
worker, and the bounded model cache of long sweeps."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import signal
import statistics
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from daejnea.cli import main  # noqa: E402
from daejnea.core.errors import DaejneaError, SweepFileError  # noqa: E402
from daejnea.study import run_experiment  # noqa: E402
from daejnea.study.sweep import (  # noqa: E402
    METRICS,
    batch_size,
    load_sweep,
    run_batch,
    run_one,
    run_sweep,
    scenario_of,
    summarize,
    sweep_runs,
    versions,
)
from daejnea.study.sweep import dataset as dataset_module  # noqa: E402
from daejnea.study.sweep.dataset import COLUMNS, DATASET, read_rows, write_batch, write_csv  # noqa: E402
from daejnea.study.sweep.spec import base_texts  # noqa: E402

SPEC = """draws = 2
seed = 7
duration = 0.1
[grid]
controller = ["fl", "ct"]
model_spread = [0.05]
sigma_q = [1e-5]
sigma_dq = [1e-3]
observer = [0.0, 300.0]
"""


@pytest.fixture
def spec(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text(SPEC)
    return load_sweep(path)


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=50) as c:
        yield c


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_runs_expand_the_grid_in_a_stable_order_with_common_seeds(spec):
    runs = sweep_runs(spec)
    assert spec.n_runs == len(runs) == 8
    assert [r["run"] for r in runs] == list(range(8))
    assert [(r["controller"], r["observer"], r["seed"]) for r in runs[:4]] == [
        ("fl", 0.0, 7), ("fl", 0.0, 8), ("fl", 300.0, 7), ("fl", 300.0, 8)]
    assert {r["seed"] for r in runs if r["controller"] == "ct"} == {7, 8}  # the same draws as fl
    assert sweep_runs(spec) == runs


@pytest.mark.parametrize("text, message", [
    ("[grid]\nstiffnes_scale = [1.0]\n", "unknown key 'stiffnes_scale' in [grid]; valid keys: controller"),
    ("[grid]\nmodel_spread = [-0.1]\n", "model_spread = [-0.1]: grid axis 'model_spread': value -0.1 is not a "
                                        "fraction in [0, 0.9)"),
    ("[grid]\ncontroller = []\n", "controller = []: an empty list of values: the grid would have no run"),
    ("[grid]\ncontroller = [\"lqr\"]\n", "grid axis 'controller': value 'lqr' is not fl, ct, robust, passivity"),
    ("[grid]\nplant = [\"bullet\"]\n", "grid axis 'plant': value 'bullet' is not own or mujoco"),
    ("[grid]\nsigma_q = [-1e-3]\n", "grid axis 'sigma_q': value -0.001 is not a noise level >= 0 [rad]"),
    ("[grid]\nfl_poles = [[-20, -20, 5, -20]]\n", "not in the open left half-plane"),
    ("draws = 0\n", "draws"),
    ("runs = 3\n", "unknown key 'runs'"),
])
def test_bad_sweep_files_name_the_file_the_key_and_what_is_valid(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SweepFileError) as err:
        load_sweep(path)
    assert "sweep file" in str(err.value) and message in str(err.value), str(err.value)


def test_sweep_on_two_workers_gives_the_numbers_of_one_run_at_a_time(spec, tmp_path, cluster, capsys):
    table = run_sweep(spec, tmp_path / "out", scheduler=cluster.scheduler_address, progress=False)
    rows = _rows(table)
    assert [int(r["run"]) for r in rows] == list(range(8))  # every run, in run order
    assert all(r["error"] == "" for r in rows)
    for r, run in zip(rows, sweep_runs(spec), strict=True):
        assert int(r["seed"]) == run["seed"] and r["controller"] == run["controller"]
        result = run_experiment(scenario_of(run, duration=spec.duration), progress=False)
        metrics = result.runs[run["controller"]].metrics
        for m in METRICS:
            if m == "wall_time_s":
                continue
            expected = metrics[m]
            assert (r[m] == "" if expected is None else float(r[m]) == expected), (r["run"], m, r[m], expected)
    assert (tmp_path / "out" / "sweep_observer.png").stat().st_size > 10_000
    meta = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert meta["bases"] == base_texts(spec) and meta["bases"][0]["robot"] == "paper"
    # and one row from the command line: `daejnea simulate` with that run's options and seed
    out = tmp_path / "sim"
    assert main(["simulate", "--controller", "ct", "--duration", "0.1", "--model-spread", "0.05",
                 "--noise", "1e-5,1e-3", "--observer", "300", "--seed", "8", "--out", str(out)]) == 0
    ct = json.loads((out / "results.json").read_text())["controllers"]["ct"]
    row = next(r for r in rows if r["controller"] == "ct" and r["observer"] == "300.0" and r["seed"] == "8")
    for m in ("object_position_error_max_m", "motor_torque_peak_Nm", "internal_force_peak_N"):
        assert float(row[m]) == ct[m], m


def test_the_command_prints_the_distribution_per_controller_and_swept_axis(spec, tmp_path, cluster, capsys):
    out = tmp_path / "out"
    assert main(["sweep", str(spec.path), "--out", str(out), "--scheduler", cluster.scheduler_address]) == 0
    printed = capsys.readouterr().out
    rows = _rows(out / "results.csv")
    summary = summarize(rows, ("controller", "observer"))
    assert list(summary) == [("fl", "0.0"), ("fl", "300.0"), ("ct", "0.0"), ("ct", "300.0")]
    for (controller, observer), s in summary.items():
        mine = [r for r in rows if (r["controller"], r["observer"]) == (controller, observer)]
        errors = [float(r["object_position_error_late_max_m"]) for r in mine]
        assert s["runs"] == len(mine) == 2 and s["diverged"] == 0
        assert s["object_position_error_late_max_m"]["median"] == pytest.approx(statistics.median(errors), rel=1e-12)
        assert s["object_position_error_late_max_m"]["max"] == max(errors)
        line = next(ln for ln in printed.splitlines() if ln.split()[:2] == [controller, observer])
        assert f"{statistics.median(errors):.2e}" in line
    diverged = [dict(rows[0], diverged_at_s="0.5"), dict(rows[1], error="ShapeError: x")]
    assert summarize(diverged + rows[2:3])[("fl",)]["diverged"] == 2
    # lost: diverged or failed, a late error above 5 cm, or more than 5% of the torques saturated
    far = dict(rows[2], object_position_error_late_max_m="0.06")
    pinned = dict(rows[3], saturated_fraction="0.2")
    near = dict(rows[4], object_position_error_late_max_m="0.049", saturated_fraction="0.05")
    lost = summarize([*diverged, far, pinned, near], ())[()]
    assert lost["runs"] == 5 and lost["diverged"] == 2 and lost["lost"] == 4
    assert all(line.split()[3] == "0" for line in printed.splitlines()
               if line.split()[:2] in ([c, o] for c, o in summary))  # the lost column


def test_the_summary_statistics_leave_out_the_lost_runs():
    """A run lost by its late error or its saturated torques counts as lost and stays out of the error and
    torque statistics (like a diverged or failed one); a group of lost runs only has no statistics."""
    base = {m: "" for m in METRICS} | {"controller": "fl", "error": "", "diverged_at_s": "", "saturated_fraction": "0"}
    errors = [0.01, 0.02, 0.8, 0.03, 0.04, 0.9]
    rows = [dict(base, object_position_error_late_max_m=str(e), motor_torque_peak_Nm=str(100 * (k + 1)))
            for k, e in enumerate(errors)]
    rows[3]["saturated_fraction"] = "0.77"  # lost: its torques at the limit
    rows[4]["diverged_at_s"] = "1.5"  # lost: diverged
    s = summarize(rows)[("fl",)]
    assert (s["runs"], s["lost"], s["diverged"]) == (6, 4, 1)
    kept = [0.01, 0.02]  # the runs not lost: 0, 1
    assert s["object_position_error_late_max_m"]["median"] == statistics.median(kept)
    assert s["object_position_error_late_max_m"]["max"] == max(kept)
    assert s["motor_torque_peak_Nm"]["max"] == 200.0
    lost = summarize([rows[2], rows[5]])[("fl",)]
    assert lost["lost"] == 2 and all(math.isnan(v) for v in lost["object_position_error_late_max_m"].values())


def _numbers(rows: list[dict]) -> list[dict]:
    """The rows without what depends on where and when they ran."""
    return [{k: v for k, v in r.items() if k not in ("wall_time_s", "worker_pid")} for r in rows]


class _Interrupted(Exception):
    pass


def _check_resumed(spec, out, cluster, reference, before: dict) -> None:
    """Resume the sweep in ``out`` whose dataset held the rows ``before`` (run -> row): the rows run now are
    exactly the others, once each; the table is the uninterrupted sweep's ``reference``, row by row, and the
    rows written before are untouched (their wall times and workers included: a rerun would change them)."""
    ran = []
    table = run_sweep(spec, out, scheduler=cluster.scheduler_address, progress=False, batch=2,
                      on_row=lambda row, n: ran.append(row["run"]))
    assert sorted(ran) == sorted(set(range(spec.n_runs)) - set(before))  # no row lost, none repeated
    rows = _rows(table)
    assert [int(r["run"]) for r in rows] == list(range(spec.n_runs))
    assert _numbers(rows) == _numbers(reference)
    dataset = read_rows(out / DATASET)
    assert sorted(dataset) == list(range(spec.n_runs))
    assert all(dataset[run] == row for run, row in before.items())
    assert not list((out / DATASET).glob(".*"))  # no temporary file left


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, cluster):
    """The rows of SPEC's sweep, run in one go (one run per task)."""
    path = tmp_path_factory.mktemp("whole") / "spec.toml"
    path.write_text(SPEC)
    return _rows(run_sweep(load_sweep(path), path.parent / "out", scheduler=cluster.scheduler_address,
                           progress=False, batch=1))


def test_a_sweep_interrupted_after_some_batches_resumes_without_losing_or_repeating_a_row(spec, tmp_path, cluster,
                                                                                          uninterrupted):
    """Batches of 2 runs; the sweep stops (an exception in this thread, from ``on_row``) while it hands out the
    rows of its second batch: the dataset holds the two batches written, whole; the resumed sweep runs the
    four others."""
    out = tmp_path / "out"

    def stop_at_the_third_row(row, written):
        if written == 3:
            raise _Interrupted

    with pytest.raises(_Interrupted):
        run_sweep(spec, out, scheduler=cluster.scheduler_address, progress=False, batch=2,
                  on_row=stop_at_the_third_row)
    before = read_rows(out / DATASET)
    assert len(before) == 4 and len(list((out / DATASET).glob("part-*.parquet"))) == 2
    assert sorted(int(r["run"]) for r in _rows(out / "results.csv")) == sorted(before)  # the export so far
    _check_resumed(spec, out, cluster, uninterrupted, before)
    other = tmp_path / "other.toml"
    other.write_text(SPEC.replace("draws = 2", "draws = 3"))
    with pytest.raises(DaejneaError, match="holds the results of another sweep"):
        run_sweep(load_sweep(other), out, scheduler=cluster.scheduler_address, progress=False)


def test_a_sweep_killed_while_writing_a_batch_loses_it_whole_and_resumes(spec, tmp_path, cluster, uninterrupted,
                                                                         monkeypatch):
    """The second batch's file is written but not yet renamed when the sweep dies: the dataset holds the first
    batch only; the resumed sweep removes the temporary file and runs the second batch again."""
    published = []

    def die_at_the_second(temporary, path):
        if published:
            raise _Interrupted
        published.append(path)
        os.replace(temporary, path)

    monkeypatch.setattr(dataset_module, "_publish", die_at_the_second)
    out = tmp_path / "out"
    with pytest.raises(_Interrupted):
        run_sweep(spec, out, scheduler=cluster.scheduler_address, progress=False, batch=2)
    assert len(list((out / DATASET).glob(".part-*.tmp"))) == 1  # the file the kill left
    monkeypatch.undo()
    before = read_rows(out / DATASET)
    assert len(before) == 2
    _check_resumed(spec, out, cluster, uninterrupted, before)


KILLED_CLIENT = """
import os, signal, sys
from daejnea.study.sweep import load_sweep, run_sweep

def kill_at_the_fifth_row(row, written):
    if written == 5:  # the third batch's file is written: SIGKILL, no clean-up of any kind
        os.kill(os.getpid(), signal.SIGKILL)

run_sweep(load_sweep(sys.argv[1]), sys.argv[2], scheduler=sys.argv[3], progress=False, batch=2,
          on_row=kill_at_the_fifth_row)
"""


def test_a_sweep_whose_process_is_killed_resumes_without_losing_or_repeating_a_row(spec, tmp_path, cluster,
                                                                                    uninterrupted):
    """``daejnea sweep``'s process is killed (SIGKILL) after its third batch: the dataset holds three whole
    batches; the resumed sweep runs the fourth."""
    import subprocess
    import sys

    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-c", KILLED_CLIENT, str(spec.path), str(out), cluster.scheduler_address],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == -signal.SIGKILL, done.stderr
    before = read_rows(out / DATASET)
    assert len(before) == 6 and not (out / "results.csv").exists()
    _check_resumed(spec, out, cluster, uninterrupted, before)


def test_rows_do_not_depend_on_their_batch_and_the_dataset_keeps_their_text(tmp_path):
    """One batch of every run of a grid (two controllers, two stiffness scales, observer on and off: runs that
    share their plan and runs that do not) gives each run's row as ``run_experiment`` gives it alone; the
    rows through the dataset and its CSV export read as the rows written directly as CSV."""
    path = tmp_path / "spec.toml"
    path.write_text(SPEC.replace("draws = 2", "draws = 1") + "stiffness_scale = [1.0, 0.8]\n")
    spec = load_sweep(path)
    runs = sweep_runs(spec)
    rows = run_batch(runs, spec, versions())
    assert [r["run"] for r in rows] == list(range(8)) and all(r["error"] == "" for r in rows)
    for r, run in zip(rows, runs, strict=True):
        result = run_experiment(scenario_of(run, duration=spec.duration), progress=False)
        metrics = result.runs[run["controller"]].metrics
        assert {m: r[m] for m in METRICS if m != "wall_time_s"} == {m: metrics[m] for m in METRICS
                                                                     if m != "wall_time_s"}, run
    assert [r["stiffness_scale"] for r in rows] == [1.0, 0.8] * 4
    folder = tmp_path / DATASET
    write_batch(folder, rows[5:])
    write_batch(folder, rows[:5])
    write_csv(list(read_rows(folder).values()), tmp_path / "results.csv")
    direct = io.StringIO()
    writer = csv.DictWriter(direct, COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    assert (tmp_path / "results.csv").read_bytes().decode() == direct.getvalue()
    write_batch(folder, rows[4:5])  # run 4 again: the dataset is refused, not read twice
    with pytest.raises(DaejneaError, match=r"run 4 is in both .*part-0000000.parquet and .*part-0000004.parquet"):
        read_rows(folder)


def test_the_batch_size_rule_and_the_spec_key(tmp_path):
    assert [batch_size(n, w) for n, w in ((8, 2), (100, 1), (800, 2), (10_000, 2), (10_000, 64))] == [1, 5, 20, 50, 8]
    path = tmp_path / "spec.toml"
    path.write_text(SPEC)
    plain = load_sweep(path)
    path.write_text("batch_size = 3\n" + SPEC)
    batched = load_sweep(path)
    assert (plain.batch_size, batched.batch_size) == (None, 3)
    assert batched.digest == plain.digest  # a row does not depend on its batch: the same table
    path.write_text("batch_size = 0\n" + SPEC)
    with pytest.raises(SweepFileError, match="batch_size = 0: expected an integer >= 1"):
        load_sweep(path)


def test_a_killed_worker_loses_no_run(tmp_path):
    """One of two workers is killed (SIGKILL) when its first batch of two runs has arrived, by the sweep's
    own ``on_row`` event (no polling): the scheduler runs its batch in flight again on the restarted
    worker, and the dataset and the table hold every run exactly once."""
    path = tmp_path / "spec.toml"
    path.write_text(SPEC.replace("draws = 2", "draws = 4"))
    spec = load_sweep(path)
    out = tmp_path / "out"
    killed = []

    def kill_at_the_second_row(row, written):
        if written == 2:  # a worker that has delivered a batch, mid-sweep: 14 runs remain
            pid = int(row["worker_pid"])
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=50) as cluster:
        table = run_sweep(spec, out, scheduler=cluster.scheduler_address, progress=False, batch=2,
                          on_row=kill_at_the_second_row)
    rows = _rows(table)
    assert [int(r["run"]) for r in rows] == list(range(16))
    assert sorted(read_rows(out / DATASET)) == list(range(16))  # a run written twice would be refused
    (pid,) = killed
    pids = [int(r["worker_pid"]) for r in rows]
    assert pid in pids and len(set(pids)) >= 2  # the killed worker's runs, and the rest done by others


def test_an_unreachable_scheduler_is_one_line_and_exit_2_after_the_connection_timeout(spec, tmp_path, capsys):
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code = main(["sweep", str(spec.path), "--out", str(tmp_path / "out"), "--scheduler", f"tcp://127.0.0.1:{port}"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    # the client gives up after its connection timeout (run_sweep's timeout, 5 s), which the line states
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port} within 5 s" in err
    assert not (tmp_path / "out").exists()  # nothing written


def _runs_nothing(monkeypatch):
    """Make running the sweep or starting a cluster fail the test."""
    import daejnea.study.sweep as sweep

    def fail(*args, **kwargs):
        raise AssertionError("a dry run ran the sweep")

    monkeypatch.setattr(sweep, "run_sweep", fail)
    monkeypatch.setattr(sweep.engine, "connect", fail)


def _check_estimate(printed: str, runs: int, workers: int, batch: int = 1) -> None:
    """A dry run's estimate: the batches, a positive time per run, and the minutes for the sweep that follow
    from them (the busiest worker's rounds of batches)."""
    lines = printed.splitlines()
    assert f"{runs} runs in {math.ceil(runs / batch)} batches of {batch} (runs per Dask task)" in lines
    line = next(ln for ln in lines if ln.startswith("estimated"))
    match = re.fullmatch(r"estimated (\S+) s per run, (\S+) min on (\d+) local workers \((\d) runs timed "
                         r"here on one core, as a worker runs them\)", line)
    assert match, line
    per_run, total = float(match[1]), float(match[2])
    assert int(match[3]) == workers and per_run > 0 and int(match[4]) == min(3, runs)
    rounds = math.ceil(math.ceil(runs / batch) / workers)
    assert total == pytest.approx(per_run * batch * rounds / 60, rel=0.01)  # both printed to 3 digits


def test_dry_run_prints_the_plan_and_an_estimate_and_runs_nothing(spec, tmp_path, capsys, monkeypatch):
    _runs_nothing(monkeypatch)
    out = tmp_path / "out"
    assert main(["sweep", str(spec.path), "--out", str(out), "--dry-run", "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    assert printed.splitlines()[0] == (f"sweep {spec.path}: 8 runs = 2 draws x grid axes controller (2), "
                                       f"model_spread (1), sigma_q (1), sigma_dq (1), observer (2)")
    _check_estimate(printed, 8, 2)
    spec.path.write_text("batch_size = 3\n" + SPEC)  # 3 batches: the busiest of 2 workers runs 2 of them
    assert main(["sweep", str(spec.path), "--out", str(out), "--dry-run", "--workers", "2"]) == 0
    _check_estimate(capsys.readouterr().out, 8, 2, batch=3)
    assert not out.exists()


WAYPOINTS = """robot = "paper"
[task]
duration = 0.1
[[task.waypoints]]
t = 0.05
xyz = [0.0, 0.0, {dz}]
[[task.waypoints]]
t = 0.1
"""


def test_dry_run_times_a_full_waypoint_run_and_stops_on_a_run_that_fails(tmp_path, capsys, monkeypatch):
    """The first run is timed in full (a shorter one would cut off the waypoints); a first run that fails
    cannot be timed: an error of the sweep (exit 1), not an estimate."""
    _runs_nothing(monkeypatch)
    spec = tmp_path / "spec.toml"
    spec.write_text('scenario = "lift.toml"\n[grid]\ncontroller = ["fl", "ct"]\n')
    (tmp_path / "lift.toml").write_text(WAYPOINTS.format(dz=0.005))
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--dry-run", "--workers", "1"]) == 0
    _check_estimate(capsys.readouterr().out, 2, 1)
    (tmp_path / "lift.toml").write_text(WAYPOINTS.format(dz=5.0))  # 5 m up: out of reach
    assert main(["sweep", str(spec), "--out", str(out), "--dry-run", "--workers", "1"]) == 1
    captured = capsys.readouterr()
    assert "estimated" not in captured.out
    err = captured.err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("daejnea: error: the first run of the sweep fails, so it cannot be timed: "), err
    spec.write_text('scenario = "lift.toml"\nduration = 0.05\n')  # ends before the last waypoint
    assert main(["sweep", str(spec), "--out", str(out), "--dry-run"]) == 2
    assert "waypoint 2: t = 0.1 s lies outside the duration" in capsys.readouterr().err
    assert not out.exists()


LOSSY = "[plant]\nspring_damping = 2.0\nviscous = 0.3\ncoulomb = 0.5\n"


def test_rows_record_the_losses_the_plant_ran_with_from_the_scenario_and_the_axes(tmp_path):
    """A scenario's [plant] losses and the grid's loss axes, each in the row as the plant had them (the
    static level not given: the Coulomb level); sweep.json's bases keep the scenario's and the robot
    file's text."""
    (tmp_path / "lossy.toml").write_text(LOSSY)
    for grid, expected in (("", {"coulomb": 0.5, "static_friction": 0.5}),
                           ("coulomb = [0.8]\nstatic_friction = [1.0]\nfriction_model = [\"tanh\"]\n",
                            {"coulomb": 0.8, "static_friction": 1.0, "friction_model": "tanh"})):
        path = tmp_path / "spec.toml"
        path.write_text(f'scenario = "lossy.toml"\nduration = 0.02\n[grid]\ncontroller = ["ct"]\n{grid}')
        spec = load_sweep(path)
        (run,) = sweep_runs(spec)
        row = run_one(run, spec.scenario, spec.robot, spec.duration)
        assert row["error"] == "", row["error"]
        want = {"spring_damping": 2.0, "viscous": 0.3, "stribeck_velocity": 0.05, "load_friction": 0.0,
                "friction_model": "stick-slip", "coulomb_velocity": 0.01, **expected}
        assert {k: row[k] for k in want} == want
        (base,) = base_texts(spec)
        assert base["scenario_text"] == LOSSY and "[elastic" in base["robot_text"]


def test_a_scenario_naming_controllers_without_a_controller_axis_is_refused_not_run_as_fl(tmp_path):
    (tmp_path / "robust.toml").write_text('[control]\ncontrollers = ["robust"]\n')
    path = tmp_path / "spec.toml"
    path.write_text('scenario = "robust.toml"\nduration = 0.02\n[grid]\nmodel_spread = [0.1]\n')
    with pytest.raises(SweepFileError, match=r"sets \[control\] controllers = \['robust'\], but a sweep runs the "
                                             r"grid's controller axis \(fl without one\): add controller = "
                                             r"\['robust'\] to \[grid\]"):
        load_sweep(path)
    path.write_text('scenario = "robust.toml"\nduration = 0.02\n[grid]\ncontroller = ["robust"]\n')
    assert [r["controller"] for r in sweep_runs(load_sweep(path))] == ["robust"]


def test_a_grid_whose_losses_are_invalid_is_one_line_naming_the_grid(tmp_path):
    (tmp_path / "lossy.toml").write_text(LOSSY)
    path = tmp_path / "spec.toml"
    path.write_text('scenario = "lossy.toml"\n[grid]\nstatic_friction = [0.2]\n')
    with pytest.raises(SweepFileError) as err:
        load_sweep(path)
    text = str(err.value)
    assert "[grid]" in text and "static_friction = 0.2 N m is below the Coulomb level 0.5 N m" in text, text
    path.write_text("[grid]\nfriction_model = [\"coulomb\"]\n")
    with pytest.raises(SweepFileError, match="grid axis 'friction_model': value 'coulomb' is not stick-slip or tanh"):
        load_sweep(path)


EXAMPLES = sorted(p for p in (Path(__file__).resolve().parents[1] / "examples" / "sweeps").glob("*.toml")
                  if not p.stem.endswith("_scenario"))


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_the_example_sweeps_load(path):
    """Each example sweep file is valid: its grid, and every base scenario and robot of its runs."""
    spec = load_sweep(path)
    assert spec.bases and len(sweep_runs(spec)) == spec.n_runs


def test_the_shared_sampled_grid_and_the_vectorized_slip_leave_every_row_as_before(tmp_path, monkeypatch):
    """A batch of robust runs (each plans again with its perturbed model) and fl runs: the trajectory is sampled
    once per thread for the scenario's plan and every perturbed model's plan, and every metric of every row is
    the one that sampling per plan gives, bit for bit; the slip (``grasp_slip``, every sample's forward
    kinematics at once) is Pinocchio's per-sample forward kinematics' to round-off."""
    import daejnea.study.metrics as metrics_module
    import daejnea.study.sweep.run as sweep_run
    from daejnea.planning import planner
    from daejnea.planning.ik import ClosedChainIK

    path = tmp_path / "spec.toml"
    path.write_text(SPEC.replace('["fl", "ct"]', '["robust", "fl"]').replace("observer = [0.0, 300.0]\n", ""))
    spec = load_sweep(path)
    runs = sweep_runs(spec)
    assert [r["controller"] for r in runs].count("robust") == 2
    sampled = []
    sample_grid = ClosedChainIK.sample_grid
    monkeypatch.setattr(ClosedChainIK, "sample_grid", lambda ik, *a: sampled.append(1) or sample_grid(ik, *a))

    def fresh():  # no plan and no sampled grid kept by an earlier test of this thread
        sweep_run._PLANS.__dict__.clear()
        planner._GRIDS.__dict__.clear()

    fresh()
    rows = run_batch(runs, spec, versions())
    assert len(sampled) == 1  # the scenario's plan samples; the two perturbed models' plans read its samples
    fresh()
    sampled.clear()
    with monkeypatch.context() as m:  # as before: each plan samples, each slip per sample by Pinocchio
        m.setattr(planner, "sampled_grid", lambda ik, trajectory, times: ik.sample_grid(trajectory, times))
        m.setattr(planner.Planner, "same_kinematics", lambda self, other: other is self)  # each model's full plan
        m.setattr(metrics_module, "frame_positions", lambda *a: None)
        before = run_batch(runs, spec, versions())
    assert len(sampled) == 3
    for r, b in zip(rows, before, strict=True):
        assert r["error"] == b["error"] == ""
        same = [m for m in METRICS if m not in ("wall_time_s", "grasp_slip_max_m")]
        assert {m: r[m] for m in same} == {m: b[m] for m in same}, r["run"]
        assert r["grasp_slip_max_m"] == pytest.approx(b["grasp_slip_max_m"], rel=1e-9, abs=1e-15)
    # a trajectory of the same motion made anew shares the grid, its samples exactly; another time grid does not
    fresh()
    sampled.clear()
    result = run_experiment(scenario_of(runs[0], duration=spec.duration), progress=False)
    assert len(sampled) == 1
    system, task = result.planned.system, result.scenario.task
    shared = planner.sampled_grid(system.ik, task.motion.trajectory(system.initial_object_pose()), task.times)
    assert len(sampled) == 1
    own = system.ik.sample_grid(task.motion.trajectory(system.initial_object_pose()), task.times)
    assert all(np.array_equal(x, y) for x, y in zip(shared, own, strict=True))
    planner.sampled_grid(system.ik, task.motion.trajectory(system.initial_object_pose()), task.times[:-1])
    assert len(sampled) == 3


def _background_config() -> dict:
    import dask

    return {key: dask.config.get(key) for key in ("distributed.worker.profile.enabled",
                                                   "distributed.worker.memory.monitor-interval",
                                                   "distributed.admin.system-monitor.interval",
                                                   "distributed.admin.tick.interval")}


def test_the_embedded_clusters_workers_keep_a_light_background():
    """The local cluster of ``daejnea sweep`` starts its workers without Dask's statistical profiler and with
    slower monitors (what they take of the cores is taken from the runs); this process's configuration is left
    as it was."""
    from daejnea.study.sweep.engine import connect

    here = _background_config()
    client, cluster = connect(None, 1, 5.0)
    with cluster, client:
        (found,) = client.run(_background_config).values()
    assert found == {"distributed.worker.profile.enabled": False, "distributed.worker.memory.monitor-interval": "1s",
                     "distributed.admin.system-monitor.interval": "2s", "distributed.admin.tick.interval": "200ms"}
    assert _background_config() == here
