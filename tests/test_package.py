"""The package's public surface and the README's promises."""

from pathlib import Path

import numpy as np
import pytest

import daejnea

ROOT = Path(__file__).resolve().parents[1]


def test_public_names_resolve():
    for name in daejnea.__all__:
        assert getattr(daejnea, name) is not None, name


def test_readme_opens_with_the_two_commands_ci_runs():
    lines = [ln for ln in (ROOT / "README.md").read_text().splitlines() if ln.strip()]
    assert lines[1] == "```bash"
    install, test = lines[2], lines[3]
    assert install == 'python -m pip install -e ".[test]" && daejnea simulate'
    assert test == "python -m pytest"
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert install in ci and test in ci


def test_both_kernel_builds_agree():
    """The x86-64-v3 build (_core_avx2, FMA) and the baseline build give the same recursion and control
    law to round-off; DAEJNEA_KERNELS chooses between them and rejects anything else."""
    import os
    import subprocess
    import sys

    from daejnea import _kernels as kn

    code = (
        "import numpy as np, sys; from daejnea import _kernels as kn; from daejnea.robots import load_robot;"
        "from daejnea.dynamics.recursion import rnea_derivatives; r = load_robot('paper', visuals=False);"
        "qs = np.random.default_rng(5).standard_normal((6, r.nv));"
        "tau = rnea_derivatives(r.model, qs);"
        "sys.stdout.write(kn.VARIANT + ' ' + ' '.join(map(repr, tau.ravel().tolist())))"
    )
    outputs = {}
    for variant in ("baseline", "avx2"):
        env = dict(os.environ, DAEJNEA_KERNELS=variant)
        run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        if variant == "avx2" and run.returncode and "_core_avx2" in run.stderr:
            pytest.skip("this build has no x86-64-v3 kernels")
        assert run.returncode == 0, run.stderr
        name, *values = run.stdout.split()
        assert name == variant
        outputs[variant] = np.array(values, float)
    a, b = outputs["baseline"], outputs["avx2"]
    assert np.allclose(a, b, rtol=0, atol=1e-12 * np.abs(a).max())
    env = dict(os.environ, DAEJNEA_KERNELS="fastest")
    run = subprocess.run([sys.executable, "-c", "import daejnea._kernels"], env=env, capture_output=True, text=True)
    assert run.returncode != 0 and "DAEJNEA_KERNELS='fastest': expected auto, baseline or avx2" in run.stderr
    assert kn.VARIANT in ("baseline", "avx2")
