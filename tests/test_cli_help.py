"""The command lines of `sitl` and `companion`: every default in the help, once; `--version`;
the old option spellings still accepted, with a warning."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from companion.cli import build_parser as companion_parser
from companion.cli import main as companion_main
from companion.fleet import FleetConfig, _companion_cmd
from mtcommon.argparsing import add_deprecated, check_required, version
from sitl.cli import build_parser as sitl_parser

PARSERS = {"sitl": sitl_parser, "companion": companion_parser}


def _commands(p: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    """The parser and every subcommand's, nested ones included."""
    yield p
    for action in p._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _commands(sub)


def _all() -> list[argparse.ArgumentParser]:
    return [c for build in PARSERS.values() for c in _commands(build())]


def _meaningful(default: object) -> bool:
    """A default worth printing: not None, SUPPRESS, a flag's False, "" or []."""
    return not (default is None or default is False or default == argparse.SUPPRESS
                or (isinstance(default, str | list) and not default))


def _help_of(p: argparse.ArgumentParser, action: argparse.Action) -> str:
    formatter = p._get_formatter()
    formatter.add_argument(action)
    return " ".join(formatter.format_help().split())


@pytest.mark.parametrize("p", _all(), ids=lambda p: p.prog)
def test_every_default_is_in_the_help_once(p: argparse.ArgumentParser) -> None:
    assert p.format_help()  # the whole help formats (no stray % in a help string)
    shown = 0
    for action in p._actions:
        if action.help == argparse.SUPPRESS or not _meaningful(action.default):
            continue
        text = _help_of(p, action)
        assert text.count("(default") == 1, f"{p.prog} {action.option_strings}: {text}"
        assert f"(default: {action.default})" in text, f"{p.prog} {action.option_strings}: {text}"
        shown += 1
    for action in p._actions:  # a default said by hand where there is none to print: one only
        if action.help not in (None, argparse.SUPPRESS) and not _meaningful(action.default):
            assert _help_of(p, action).count("(default") <= 1, f"{p.prog} {action.option_strings}"


def test_every_subcommand_is_covered() -> None:
    progs = {p.prog for p in _all()}
    assert {"sitl run", "sitl params", "companion fly", "companion fleet", "companion eval",
            "companion mission check", "companion px4-compare"} <= progs
    assert len(progs) == 2 + 2 + 14 + 3  # the two tools, sitl's 2, companion's 14, mission's 3


@pytest.mark.parametrize("name", sorted(PARSERS))
def test_version_prints_the_installed_version(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        PARSERS[name]().parse_args(["--version"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    assert out.strip() == f"{name} {version()}"
    assert version()[0].isdigit()  # the tests run on an installed (editable) distribution


@pytest.mark.parametrize(("argv", "old", "new", "dest", "value"), [
    (["fly", "m.yaml", "--fc-profile", "pd"], "--fc-profile", "--fc", "fc", "pd"),
    (["fly", "m.yaml", "--time-scale", "2"], "--time-scale", "--speed", "speed", 2.0),
    (["fleet", "--n", "2", "--mission", "m.yaml", "--fc-profile", "pd"], "--fc-profile", "--fc",
     "fc", "pd"),
    (["fly", "m.yaml", "--fault", "F1star"], "--fault", "--fault-label", "fault_label", "F1star"),
    (["dataset", "--out", "d", "--faults", "broad"], "--faults", "--spec", "spec", Path("broad")),
    (["dataset", "--out", "d", "--vehicle", "x500"], "--vehicle", "--airframe", "airframe", "x500"),
    (["predict-report", "--data", "d", "--scenarios", "F1*"], "--scenarios", "--only", "only", "F1*"),
])
def test_old_spellings_still_work_and_warn(argv: list[str], old: str, new: str, dest: str,
                                           value: object, capsys: pytest.CaptureFixture[str]) -> None:
    args = companion_parser().parse_args(argv)
    assert getattr(args, dest) == value
    err = capsys.readouterr().err
    assert f"{old} is deprecated, use {new}" in err
    assert len(err.splitlines()) == 1
    new_argv = [new if a == old else a for a in argv]
    assert getattr(companion_parser().parse_args(new_argv), dest) == value
    assert capsys.readouterr().err == ""
    without = companion_parser().parse_args(argv[:argv.index(old)])  # the new one's default
    assert getattr(without, dest) == {"fc": "px4", "speed": 1.0, "fault_label": "none"}.get(dest)


def test_an_airframe_is_one_spelling_in_sitl_and_companion(capsys: pytest.CaptureFixture[str]) -> None:
    """`--airframe` is the vehicle model in `sitl run` and `companion dataset`; `--vehicle` is
    the vehicle's id in `fly`, `command` and the ground link."""
    args = PARSERS["sitl"]().parse_args(["run", "--vehicle", "x500"])
    assert args.airframe == "x500"
    assert "sitl run: --vehicle is deprecated, use --airframe" in capsys.readouterr().err
    assert PARSERS["sitl"]().parse_args(["run"]).airframe == "hummingbird"


def test_a_required_option_is_required_under_either_spelling(
        capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser(prog="tool")
    parser.add_argument("--spec", required=True)
    add_deprecated(parser, "--faults", "--spec")
    with pytest.raises(SystemExit) as stop:
        check_required(parser, parser.parse_args([]))
    assert stop.value.code == 2
    assert "the following arguments are required: --spec (or --faults)" in capsys.readouterr().err
    for given in (["--spec", "x"], ["--faults", "x"]):
        args = parser.parse_args(given)
        check_required(parser, args)
        assert args.spec == "x"


def test_dataset_takes_a_spec_under_either_spelling_or_logs(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert companion_main(["dataset", "--out", "d"]) == 2
    assert "give exactly one of --spec (fly a spec in the SITL) or --from-log" in \
        capsys.readouterr().err
    assert companion_main(["dataset", "--faults", "nowhere.yaml", "--out", "d"]) == 2
    assert "nowhere.yaml" in capsys.readouterr().err  # taken as --spec: the file is looked for


def test_old_spellings_are_hidden_from_the_help() -> None:
    commands = {p.prog: p for p in _commands(companion_parser())}
    for name in ("companion fly", "companion fleet"):
        text = commands[name].format_help()
        assert "--fc-profile" not in text
        assert "--time-scale" not in text
        assert "--fc" in text


def test_the_fleet_starts_its_companions_with_the_current_spellings(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = FleetConfig(n=1, mission=Path("missions/paper-slalom.yaml"), fc_profile="pd", speed=2.0,
                      out=tmp_path)
    cmd = _companion_cmd(cfg, 1, "vehicle-1", tmp_path / "r.json", ())
    args = companion_parser().parse_args(cmd[cmd.index("fly"):])
    assert (args.fc, args.speed) == ("pd", 2.0)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("argv", [["companion", "models", "list"], ["sitl", "params"]])
def test_a_reader_that_left_ends_the_output_quietly(argv: list[str]) -> None:
    """`companion models list | head`, `sitl params | head`: the reader gone, no traceback."""
    r, w = os.pipe()
    os.close(r)  # every write to w now fails with EPIPE
    try:
        done = subprocess.run([sys.executable, "-m", *argv], stdout=w,
                              stderr=subprocess.PIPE, text=True, timeout=120, check=False)
    finally:
        os.close(w)
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
