"""One step of a sensed `passivity` run on the PR2 example against `pin.rnea` on the PR2 model, in the compiled
loop and in the Python loop, beside `robust`'s in the same run (docs/loop.md).

Measured as `daejnea bench` measures the sensed `robust` step: the run's closed-loop CPU time
(`ControllerRun.loop_cpu`) over its control periods, sensed as the robustness studies sense it
(`daejnea.bench.PR2_SENSING`), the compiled loop's over three runs (median, min, max), the Python loop's
over one. Needs the source tree and `daejnea[robots]`; about 20 s.
"""

import os
import sys

import numpy as np
import pinocchio as pin

from daejnea.bench import PR2_SENSING, _pr2_scenario, timeit_rounds
from daejnea.sim.loop import LOOP_ENV
from daejnea.study.experiment import run_experiment


def per_step(scenario, name: str) -> tuple[list[float], float, int]:
    """The compiled loop's CPU per step over three runs, the Python loop's over one, the steps."""
    sensed = scenario.with_options(controllers=(name,), **PR2_SENSING)
    compiled = [run_experiment(sensed, progress=False).runs[name].loop_cpu for _ in range(3)]
    os.environ[LOOP_ENV] = "python"
    try:
        python = run_experiment(sensed, progress=False).runs[name]
    finally:
        del os.environ[LOOP_ENV]
    steps = python.t.size - 1
    return [c / steps for c in compiled], python.loop_cpu / steps, steps


def main() -> None:
    scenario = _pr2_scenario()
    if scenario is None:
        sys.exit("the PR2 example needs the source tree and daejnea[robots]")
    steps = {name: per_step(scenario, name) for name in ("passivity", "robust")}
    model = scenario.robot.model
    data = model.createData()
    qs = np.random.default_rng(2).standard_normal((3, model.nv))
    t_pin = timeit_rounds({"pin.rnea": lambda: pin.rnea(model, data, qs[0], qs[1], qs[2])})["pin.rnea"].median
    print(f"pin.rnea {t_pin * 1e6:.2f} us; load {os.getloadavg()[0]:.1f}")
    for name, (compiled, python, n) in steps.items():
        med = float(np.median(compiled))
        print(f"sensed {name}, {n} steps: compiled {med * 1e6:.1f} us = {med / t_pin:.1f}x pin.rnea (min "
              f"{min(compiled) / t_pin:.1f}x, max {max(compiled) / t_pin:.1f}x); Python loop {python * 1e6:.1f} us "
              f"= {python / t_pin:.1f}x")


if __name__ == "__main__":
    main()
