"""The command line: `daejnea info` and the one-line error contract."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from daejnea.cli import main
from daejnea.robots.paper import PAPER_URDF


def test_info_paper(capsys, paper_arm):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    for name in paper_arm.arm_joints[0] + paper_arm.arm_joints[1]:
        assert name in out
    assert "total moving mass: 33.6000 kg" in out
    Ma, Mb = paper_arm.ee_placements()
    d = np.linalg.norm(Ma.translation - Mb.translation)
    assert f"distance between the end-effectors at q0: {d:.4f} m" in out
    assert "0.1564 m" in out
    assert "stiffness K [N m/rad]" in out and "1000.0" in out
    assert "payload: mass 3.2 kg" in out


def test_info_baxter(capsys):
    assert main(["info", "--robot", "baxter"]) == 0
    out = capsys.readouterr().out
    assert "left_s0" in out and "right_w2" in out and "left_gripper" in out
    assert "distance between the end-effectors at q0: 0.3000 m (z_a . z_b = -1.0000)" in out


def test_info_robot_file(capsys, tmp_path):
    robot = tmp_path / "robot.toml"
    robot.write_text(f'''urdf = "{PAPER_URDF}"
ee_frames = ["a_link7", "b_link7"]
[q0]
{chr(10).join(f"{k}_joint{i} = 0.0" for k in "ab" for i in range(1, 8))}
[elastic.default]
stiffness = 500.0
motor_inertia = 0.5
[payload]
mass = 1.0
inertia = {{ ixx = 0.01, ixy = 0.0, ixz = 0.0, iyy = 0.01, iyz = 0.0, izz = 0.01 }}
size = [0.1, 0.1, 0.1]
''')
    assert main(["info", "--robot", str(robot)]) == 0
    out = capsys.readouterr().out
    assert "'a_link7'" in out and "500.0" in out and str(robot) in out


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("daejnea: error: ")
    assert "Traceback" not in err
    return lines[0]


def test_missing_robot_file_is_one_line(capsys, tmp_path):
    path = tmp_path / "missing.toml"
    assert main(["info", "--robot", str(path)]) == 2
    assert _one_error_line(capsys) == f"daejnea: error: robot file {str(path)!r}: file not found"


def test_urdf_instead_of_a_robot_file_is_one_line(capsys):
    assert main(["info", "--robot", str(PAPER_URDF)]) == 2
    line = _one_error_line(capsys)
    assert "this is a URDF; daejnea needs a robot file" in line and "daejnea robot-template" in line


def test_argparse_errors_exit_non_zero(capsys):
    assert main(["info", "--robot"]) == 2
    assert "expected one argument" in capsys.readouterr().err
    assert main([]) == 2
    assert main(["bogus"]) == 2


def test_subprocess_error_has_no_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "daejnea.cli", "info", "--robot", str(tmp_path / "x.toml")],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.splitlines() == [f"daejnea: error: robot file {str(tmp_path / 'x.toml')!r}: file not found"]
    assert r.stdout == ""


def test_values_with_a_minus_sign_are_values():
    """``--ct-poles -2,-2`` (as docs/results.md writes it) is the option's value, not another option."""
    from daejnea.cli import build_parser

    args = build_parser().parse_args(["simulate", "--ct-poles", "-2,-2", "--fl-poles", "-20,-20,-20,-20",
                                      "--squeeze", "-1e-3", "--model-error", "-.1", "--no-files"])
    assert tuple(args.ct_poles) == (-2.0, -2.0) and tuple(args.fl_poles) == (-20.0,) * 4
    assert args.squeeze == -1e-3 and args.model_error == -0.1 and args.no_files


def test_a_missing_optional_package_names_its_extra(capsys, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` now raises ImportError
    assert main(["validate", "--out", str(tmp_path)]) == 2
    assert _one_error_line(capsys) == ("daejnea: error: the MuJoCo twin (daejnea validate) needs the 'mujoco' "
                                       "package, which is not installed: pip install 'daejnea[validate]'")
