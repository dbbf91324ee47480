"""Benchmark of daejnea's kernels against pinocchio.rnea (the same as `daejnea bench`)."""

from daejnea.bench import run_bench

if __name__ == "__main__":
    for line in run_bench().lines():
        print(line)
