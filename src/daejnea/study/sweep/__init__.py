"""Robustness studies: a grid and Monte Carlo sweep of closed-loop runs on Dask (``daejnea sweep``).

A sweep spec (TOML) names a base scenario, the number of Monte Carlo ``draws`` per grid point, a
``seed``, and a ``[grid]`` of axes whose every combination is run::

    scenario = "lift.toml"          # optional base scenario file (default: the paper's experiment)
    draws = 100                     # runs per grid point, with seeds seed + 0 .. seed + draws - 1
    seed = 0
    duration = 2.0                  # optional: overrides the scenario's task duration [s]
    batch_size = 20                 # optional: runs per Dask task (default: engine.batch_size's rule)

    [grid]                          # every axis optional; one value = fixed for every run
    controller = ["fl", "ct"]
    model_spread = [0.1]            # each mass, inertia, K and B of the controllers' model off by its own
                                    # random fraction in [-spread, spread] (drawn from the run's seed)
    sigma_q = [1e-5]                # [rad] position noise, link and motor side
    sigma_dq = [1e-3]               # [rad/s] velocity noise, link and motor side
    encoder_counts = [1048576]      # counts per revolution, link and motor side (0: exact positions)
    velocity = ["difference"]       # "measured" or "difference"
    delay = [0]                     # [samples]
    observer = [0.0, 300.0]         # [rad/s] model-based state observer (0: none)
    stiffness_scale = [0.5, 1.0]    # the robot's joint stiffness (plant and model) times this
    spring_damping = [0.0]          # [N m s/rad] the plant's losses (each row records those its plant had):
    coulomb = [0.0, 1.0]            # [N m] and viscous, static_friction, stribeck_velocity, load_friction,
    friction_model = ["stick-slip"] # friction_model, coulomb_velocity (daejnea.robots.losses)
    fl_poles = [[-20, -20, -20, -20]]
    ct_poles = [[-20, -20]]
    robot = ["paper"]               # built-in robots or robot files (relative to the spec)
    scenario = ["a.toml", "b.toml"] # scenario files (relative to the spec), instead of the top-level one

Every run is one controller on one scenario: it plans, simulates (a diverging loop is a result: its
time is in the table) and returns one row of the results table: the run number, the draw, the seed,
every axis value and every metric. Runs with the same draw share the seed, hence the same model
errors and the same measurement noise (common random numbers: controllers and axis values are
compared on the same draws). ``daejnea simulate`` with the row's options and ``--seed`` reproduces a
row.

:func:`load_sweep` loads every scenario and robot of the sweep once and keeps the contents of the
files a run reads: the scenario files, the robot files and their URDFs (not their meshes: a run
loads no visuals). :func:`run_sweep` submits the runs to a ``distributed.Client``: an embedded
``LocalCluster`` (one single-threaded worker process per core) or an existing scheduler, on any
machines. The runs carry those contents; each worker process writes them once into a private
temporary folder and loads from there (a built-in robot, and a URDF named by a ``package://`` URI
of an installed package such as example-robot-data, resolve on the worker), so the workers need
daejnea but not the spec's folder. Each worker's daejnea, Pinocchio and numpy must be the client's
(``sweep.json`` records them), and the URDF it loads must have the client's SHA-256.

A run that cannot start on a worker (another version, a file, an import, a package the worker lacks)
is no result: the sweep stops with a :class:`SweepError` that says what to fix (``daejnea sweep``
exits 1), and no row is written for it. A run that fails as a run (an unreachable plan, a singular
chain) is a row with its error; a diverging run is a row with its divergence time.

Each Dask task runs a batch of runs (:func:`~daejnea.study.sweep.engine.batch_size`); a row does not
depend on its batch. Each batch's rows are written, as it arrives, as one file of the Parquet dataset
``results.parquet`` (:mod:`~daejnea.study.sweep.dataset`: written whole or not at all), so a sweep
interrupted at any point resumes from the dataset without losing or repeating a row (``sweep.json``
keeps the spec it belongs to); ``results.csv`` is its export, written at the end. A worker that dies
loses nothing (the scheduler runs its tasks again).
"""
from __future__ import annotations

from daejnea.study.sweep.engine import (
    SweepEstimate,
    batch_size,
    connect,
    estimate_sweep,
    plot_sweep,
    run_batch,
    run_sweep,
    run_task,
    summarize,
    versions,
)
from daejnea.study.sweep.run import METRICS, SweepError, run_one, scenario_of
from daejnea.study.sweep.spec import AXES, RUN_DEFAULTS, SweepSpec, load_sweep, sweep_runs, swept_axes

__all__ = ["AXES", "METRICS", "RUN_DEFAULTS", "SweepError", "SweepEstimate", "SweepSpec", "batch_size", "connect",
           "estimate_sweep", "load_sweep", "plot_sweep", "run_batch", "run_one", "run_sweep", "run_task", "scenario_of",
           "summarize", "swept_axes", "sweep_runs", "versions"]
