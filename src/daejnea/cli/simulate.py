"""``daejnea simulate``: a scenario's plan tracked in closed loop by each controller."""

from __future__ import annotations

import argparse

from daejnea.cli.common import Command, report_limits
from daejnea.cli.options import CONTROL_OPTIONS, add_loop_arguments, add_option, add_task_arguments, scenario_from_args
from daejnea.study.control import CONTROLLER_NAMES, DEFAULT_CONTROLLERS


def configure(parser: argparse.ArgumentParser) -> None:
    add_task_arguments(parser)
    for name in CONTROL_OPTIONS:
        add_option(parser, name)
    add_loop_arguments(parser)
    parser.add_argument("--out", default="daejnea-out", help="output folder (default %(default)s)")
    parser.add_argument("--json", default=None, help="results JSON (default OUT/results.json)")
    parser.add_argument("--html", default=None, help="meshcat HTML replay (default OUT/replay.html)")
    parser.add_argument("--no-files", action="store_true", help="print the table only")


def run(args: argparse.Namespace) -> int:
    from daejnea.study.experiment import run_experiment
    from daejnea.study.outputs import format_table, write_outputs
    from daejnea.viz.background import BackgroundPlots

    scenario = scenario_from_args(args)
    # the figures' process starts now: matplotlib loads on another core while this one simulates
    plots = None if args.no_files else BackgroundPlots()
    try:
        result = run_experiment(scenario, progress=None, allow_violations=args.allow_limit_violations)
        print(format_table(result))
        crossed = report_limits(result.planned.violations, "plan")
        for name, run in result.runs.items():
            crossed += report_limits(run.violations, f"{name} run")
        if not args.no_files:
            write_outputs(result, args.out, json_path=args.json, html_path=args.html, plots=plots)
    finally:
        if plots is not None:
            plots.close()
    return 1 if crossed and args.strict else 0


COMMAND = Command("simulate", "the closed-loop experiment: plan the scenario's object motion with the DA-EJNEA, "
                  "then track it on the elastic plant with each of its controllers (--controller, by default "
                  + "; ".join(f"{c}: {CONTROLLER_NAMES[c]}" for c in DEFAULT_CONTROLLERS)
                  + "); without a scenario, the paper's Section V.B; print the metrics table (lost runs marked) "
                  "and write plots, results.json, runs.npz and a replay", configure, run)
