"""Memory of a long sweep in one process: the resident set size every 100 of 1000 short runs, each with
its own randomly perturbed model (what a Dask worker does). Usage: python scripts/sweep_memory.py [RUNS]"""

import resource
import sys

from daejnea.study.sweep import RUN_DEFAULTS, run_one


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


if __name__ == "__main__":
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    for k in range(runs):
        run = dict(RUN_DEFAULTS, run=k, draw=k, seed=k, model_spread=0.1, sigma_q=1e-5, sigma_dq=1e-3)
        row = run_one(run, duration=0.01)
        assert not row["error"], row["error"]
        if k % 100 == 0 or k == runs - 1:
            print(f"run {k:5d}: RSS {rss_mb():7.1f} MB", flush=True)
