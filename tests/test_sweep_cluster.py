"""`daejnea sweep --scheduler` on a cluster of `dask scheduler` and `dask worker` processes (localhost)
whose workers cannot read the spec's folder: the runs carry their files, the rows are the local sweep's,
the workers' versions are recorded and checked, and a run that cannot start on a worker stops the sweep
(exit 1) without a row."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

import pinocchio as pin  # noqa: E402

import daejnea  # noqa: E402
from daejnea.cli import main  # noqa: E402
from daejnea.robots.builtin import builtin_robot_file, data_path  # noqa: E402
from daejnea.study.sweep import (  # noqa: E402
    SweepError,
    load_sweep,
    run_sweep,
    run_task,
    sweep_runs,
    versions,
)

SPEC = """scenario = "scenario.toml"
draws = 2
seed = 3
[grid]
controller = ["fl", "ct"]
model_spread = [0.05]
sigma_q = [1e-5]
"""
SCENARIO = """robot = "paper_copy.toml"
[task]
duration = 0.1
"""


def _dask() -> str:
    here = [str(Path(sys.executable).parent), os.environ.get("PATH", "")]  # this venv's first
    found = shutil.which("dask", path=os.pathsep.join(here))
    if found is None:
        pytest.skip("the dask command line is not installed")
    return found


@contextlib.contextmanager
def _dask_cluster(home: Path, workers: int, preload: Path | None = None):
    """The address of a `dask scheduler` with ``workers`` `dask worker` processes, on 127.0.0.1, run in
    ``home``; every process is stopped on exit (the workers first)."""
    dask, file = _dask(), home / "scheduler.json"
    procs: list[subprocess.Popen] = []

    def start(*args: str) -> None:
        with open(home / f"process-{len(procs)}.log", "wb") as log:
            procs.append(subprocess.Popen([dask, *args], cwd=home, stdout=log, stderr=subprocess.STDOUT))

    try:
        start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
              str(file))
        deadline = time.monotonic() + 60
        address = None
        while address is None:  # the scheduler writes its file in steps: read it once it parses
            try:
                address = json.loads(file.read_text())["address"]
            except (FileNotFoundError, json.JSONDecodeError, KeyError):
                assert procs[0].poll() is None and time.monotonic() < deadline, \
                    (home / "process-0.log").read_text()
                time.sleep(0.05)
        for _ in range(workers):
            start("worker", "--scheduler-file", str(file), "--host", "127.0.0.1", "--nthreads", "1",
                  "--no-nanny", "--no-dashboard", "--local-directory", str(home / "scratch"),
                  *(["--preload", str(preload)] if preload else []))
        with distributed.Client(address, timeout="30s") as client:
            client.wait_for_workers(workers, timeout=60)
        yield address
    finally:
        for p in procs[1:] + procs[:1]:  # a scheduler stopped before its workers can leave them hanging
            p.terminate()
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    with _dask_cluster(tmp_path_factory.mktemp("dask"), 2) as address:
        yield address


def _spec_folder(folder: Path) -> Path:
    """A sweep of a scenario on a copy of the paper's robot file and URDF, all in ``folder``; its spec."""
    folder.mkdir()
    shutil.copy(builtin_robot_file("paper"), folder / "paper_copy.toml")
    shutil.copy(data_path("dual_arm.urdf"), folder / "dual_arm.urdf")
    (folder / "scenario.toml").write_text(SCENARIO)
    (folder / "spec.toml").write_text(SPEC)
    return folder / "spec.toml"


def _rows(table) -> list[dict]:
    with open(table, newline="") as f:
        return list(csv.DictReader(f))


def _numbers(rows: list[dict]) -> list[dict]:
    """The rows without what depends on where and when they ran."""
    return [{k: v for k, v in r.items() if k not in ("wall_time_s", "worker_pid")} for r in rows]


def test_a_sweep_on_workers_that_cannot_read_its_folder_gives_the_local_sweeps_rows(tmp_path, scheduler):
    spec = load_sweep(_spec_folder(tmp_path / "spec"))
    local = _rows(run_sweep(spec, tmp_path / "local", workers=1, progress=False))
    shutil.rmtree(tmp_path / "spec")  # the spec, the scenario, the robot file and the URDF: gone
    out = tmp_path / "remote"
    remote = _rows(run_sweep(spec, out, scheduler=scheduler, progress=False))
    assert [int(r["run"]) for r in remote] == list(range(4)) and all(r["error"] == "" for r in remote)
    assert _numbers(remote) == _numbers(local)
    recorded = json.loads((out / "sweep.json").read_text())["versions"]
    mine = {"daejnea": daejnea.__version__, "pinocchio": pin.__version__, "numpy": np.__version__}
    assert recorded["client"] == mine
    assert len(recorded["workers"]) == 2 and all(v == mine for v in recorded["workers"].values())


def test_a_worker_with_another_version_is_refused_in_one_line_before_any_run(tmp_path, scheduler, capsys,
                                                                             monkeypatch):
    spec = _spec_folder(tmp_path / "spec")
    workers = daejnea.__version__
    monkeypatch.setattr(daejnea, "__version__", "0.0.0+client")  # this client's, not the workers'
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--scheduler", scheduler]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("daejnea: error: the Dask worker tcp://127.0.0.1:"), err
    others = f"pinocchio {pin.__version__}, numpy {np.__version__}"
    assert (f"runs daejnea {workers}, {others}, this client daejnea 0.0.0+client, {others}: install the "
            f"client's versions on every worker") in err[0]
    assert not out.exists()


def test_a_run_that_cannot_start_on_a_worker_is_an_error_of_the_sweep_exit_1_and_no_row(tmp_path, capsys):
    """A worker without example-robot-data cannot load Baxter: the sweep stops in one line that names the fix;
    it is not a row."""
    home = tmp_path / "dask"
    home.mkdir()
    preload = home / "no_example_robot_data.py"
    preload.write_text("import daejnea.robots.urdf\n\ndaejnea.robots.urdf.cmeel_share = lambda: None\n")
    spec = tmp_path / "spec.toml"
    spec.write_text('robot = "baxter"\nduration = 0.05\ndraws = 2\n')
    out = tmp_path / "out"
    with _dask_cluster(home, 1, preload) as address:
        assert main(["sweep", str(spec), "--out", str(out), "--scheduler", address]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "daejnea: error: run " in err[0] and " cannot start on " in err[0], err
    assert "example-robot-data is not installed: pip install 'daejnea[robots]'" in err[0]
    assert _rows(out / "results.csv") == []


def test_the_worker_checks_the_urdf_it_loads_against_the_clients_sha256(tmp_path):
    spec = load_sweep(_spec_folder(tmp_path / "spec"))
    files = {k: v + b"<!-- changed -->\n" if k.endswith(".urdf") else v for k, v in spec.files.items()}
    with pytest.raises(SweepError, match=r"dual_arm.urdf has SHA-256 [0-9a-f]{64} on .*, [0-9a-f]{64} on the "
                                         r"client: install the client's packages on every worker"):
        run_task(sweep_runs(spec)[0], replace(spec, files=files), versions())
