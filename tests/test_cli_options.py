"""Every flag from one declaration (daejnea.cli.options): the help's defaults are the default scenario's
values, composed and word-valued flags set their fields, excite's flags come from its fields, and
docs/command-line.md is the page the declarations generate."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import pytest

from daejnea.cli import build_parser, main
from daejnea.cli.docs import command_line_markdown
from daejnea.cli.options import add_fields, scenario_from_args
from daejnea.config.schema import param
from daejnea.identification.excite import Excitation
from daejnea.study.options import OPTIONS, default_text
from daejnea.study.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]


def _command(name: str) -> argparse.ArgumentParser:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


def _value_in(scenario: Scenario, target: str):
    """The value a scenario holds at an option's target (``task.duration``, ``motion.amplitude``, ...)."""
    part, _, key = target.rpartition(".")
    if part == "robot":  # stiffness_scale: a factor on the robot's own stiffness
        return 1.0
    owner = {"": scenario, "task": scenario.task, "motion": scenario.task.motion, "control": scenario.control,
             "sensing": scenario.sensing, "dissipation": scenario.dissipation}[part]
    return getattr(owner, key)


def test_every_flags_help_shows_the_default_scenarios_value(paper_arm):
    """The default in each flag's help is what the scenario holds when the flag is not given."""
    scenario = Scenario(paper_arm)
    flags = {a.dest: a for name in ("plan", "simulate") for a in _command(name)._actions}
    shown = 0
    for name, option in OPTIONS.items():
        if not option.flag:
            assert name not in flags, name
            continue
        action = flags[name]
        value = (tuple(_value_in(scenario, OPTIONS[p].targets[0]) for p in option.parts) if option.parts
                 else _value_in(scenario, option.targets[0]))
        if option.words is not None:
            value = next(w for w, v in option.words.items() if v == value)
        # a drive loss defaults to the robot file's (the paper's robot has none: the field's default)
        shown_default = (f"(default: the robot file's [elastic] value, else {default_text(value)})"
                         if option.from_robot_file else f"(default {default_text(value)})")
        assert action.help.endswith(shown_default), (name, action.help)
        assert action.default is None  # not given: the scenario file's value holds
        shown += 1
    # the 24 flags, the redundancy law and timing, and the drive's static friction, Stribeck velocity, load
    # friction and friction model, the wrist sensor
    assert shown == sum(o.flag for o in OPTIONS.values()) == 32


def test_no_declared_help_holds_a_default_of_its_own():
    for option in OPTIONS.values():
        assert "default" not in (option.help or ""), option.name


def test_the_help_follows_a_changed_declaration():
    @dataclass(frozen=True)
    class Settings:
        period: float = param(0.25, kind="number", unit="s", minimum="> 0", help="the period")
        count: int = param(7, kind="integer", minimum=0, help="how many")

    parser = argparse.ArgumentParser()
    add_fields(parser, Settings)
    period, count = parser._actions[1:]
    assert period.help == "the period [s] (default 0.25)" and period.default == 0.25
    assert count.help == "how many (default 7)" and count.default == 7
    assert parser.parse_args(["--period", "0.5"]).period == 0.5


def test_excite_takes_its_fields_flags():
    excite = _command("excite")
    defaults = {a.dest: a.default for a in excite._actions}
    for name in ("duration", "dt", "squeeze", "seed"):
        assert defaults[name] == getattr(Excitation(), name), name
    args = build_parser().parse_args(["excite", "--duration", "4", "--seed", "3", "--out", "x.toml"])
    assert (args.duration, args.seed, args.dt, args.squeeze) == (4.0, 3, Excitation.dt, Excitation.squeeze)


def test_composed_and_word_flags_set_their_fields(paper_arm):
    args = build_parser().parse_args(["simulate", "--noise", "2e-5,3e-3", "--friction", "0.2,0.4", "--hold", "plain",
                                      "--controller", "fl,robust", "--torque-limit", "12.5"])
    s = scenario_from_args(args)
    assert (s.sensing.sigma_q, s.sensing.sigma_theta, s.sensing.sigma_dq, s.sensing.sigma_dtheta) == (
        2e-5, 2e-5, 3e-3, 3e-3)
    assert (s.dissipation.viscous, s.dissipation.coulomb) == (0.2, 0.4)
    assert s.control.hold_compensation is False and s.control.controllers == ("fl", "robust")
    assert s.sensing.torque_limit == 12.5
    assert Scenario(paper_arm).with_options(noise=(1e-4, 0.0)).sensing.sigma_theta == 1e-4


@pytest.mark.parametrize(("flags", "says"), [
    (["--noise", "1e-5"], "argument --noise: expected 2 comma-separated numbers, got '1e-5'"),
    (["--friction", "a,b"], "argument --friction: expected 2 comma-separated numbers, got 'a,b'"),
    (["--hold", "maybe"], "argument --hold: invalid choice 'maybe' (choose from extrapolated, plain)"),
    (["--torque-limit", "lots"], "argument --torque-limit: expected \"effort\" or a torque [N m], got 'lots'"),
    (["--fl-poles", "x"], "argument --fl-poles: expected comma-separated poles like -20,-20,-20,-20, got 'x'"),
    (["--delay", "-1"], "argument --delay: must be >= 0, got -1"),
    (["--seed", "1.5"], "argument --seed: expected an integer, got '1.5'"),
])
def test_a_bad_flag_value_is_one_line(capsys, flags, says):
    assert main(["simulate", *flags]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("daejnea: error: ") and says in line, line


def test_excite_checks_its_fields_ranges(capsys):
    assert main(["excite", "--seed", "-3", "--out", "x.toml"]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert "argument --seed: must be >= 0, got -3" in line


def test_the_command_line_page_is_generated_from_the_declarations():
    """docs/command-line.md is what `python -m daejnea.cli.docs` writes: regenerate it after changing a flag."""
    committed = (ROOT / "docs" / "command-line.md").read_text(encoding="utf-8")
    assert committed == command_line_markdown(), "docs/command-line.md is stale: run `python -m daejnea.cli.docs`"


def test_the_page_lists_every_command_and_flag():
    page = command_line_markdown()
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, command in sub.choices.items():
        section = page.split(f"## daejnea {name}\n")[1].split("\n## ")[0]
        for action in command._actions:
            for flag in action.option_strings:
                if flag not in ("-h", "--help"):
                    assert f"| `{flag}`" in section, (name, flag)


def test_the_page_writer_writes_the_page(tmp_path, capsys):
    from daejnea.cli.docs import main as write_page

    path = tmp_path / "command-line.md"
    assert write_page([str(path)]) == 0
    assert path.read_text(encoding="utf-8") == command_line_markdown()
    assert capsys.readouterr().out == f"wrote {path}\n"
