"""What the `sitl` and `companion` command lines share: the help format, `--version`, and
deprecated option spellings kept working."""

from __future__ import annotations

import argparse
import os
import sys
import textwrap
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as installed
from typing import Any

DISTRIBUTION = "meta-tracking"


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default, except where there is nothing to say: no
    default (None: the help says what happens then), a flag's False, an empty string or an
    empty repeatable list."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        default = action.default
        if default is None or default is False or (isinstance(default, str | list) and not default):
            return action.help
        return super()._get_help_string(action)

    def _split_lines(self, text: str, width: int) -> list[str]:
        # never at a hyphen: names such as paper-slalom or udpin://0.0.0.0:14540 stay whole
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


class RawDescriptionHelpFormatter(HelpFormatter, argparse.RawDescriptionHelpFormatter):
    """The same, with the description and epilog printed as written (a table)."""


def version() -> str:
    """The installed distribution's version; a source tree that was never installed says so."""
    try:
        return installed(DISTRIBUTION)
    except PackageNotFoundError:
        return "unknown (a source tree, not installed)"


def add_version(p: argparse.ArgumentParser) -> None:
    p.add_argument("--version", action="version", version=f"%(prog)s {version()}")


class _Deprecated(argparse.Action):
    """An old spelling of an option: stores into the new one's destination, warns on stderr."""

    def __init__(self, option_strings: Sequence[str], dest: str, new: str, **kw: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        print(f"{parser.prog}: {option_string} is deprecated, use {self.new}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_deprecated(p: argparse.ArgumentParser, old: str, new: str, **kw: Any) -> None:
    """Accept `old` as a hidden alias of the option `new` already added to `p` (the same
    destination, type and choices)."""
    target = next(a for a in p._actions if new in a.option_strings)
    if target.type is not None:
        kw["type"] = target.type
    if target.required:
        # argparse counts only `new` itself as given: the requirement moves to check_required()
        target.required = False
        target.help = f"{target.help} (required)"
        p.set_defaults(**{_REQUIRED + target.dest: f"{new} (or {old})"})
    p.add_argument(old, action=_Deprecated, new=new, dest=target.dest, choices=target.choices,
                   metavar=target.metavar, default=argparse.SUPPRESS, help=argparse.SUPPRESS, **kw)


_REQUIRED = "_required__"


def check_required(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse, as argparse does, a required option given by neither spelling."""
    for key, spelling in list(vars(args).items()):
        if key.startswith(_REQUIRED):
            delattr(args, key)
            if getattr(args, key.removeprefix(_REQUIRED), None) is None:
                parser.error(f"the following arguments are required: {spelling}")


def reader_left() -> int:
    """After a BrokenPipeError on stdout (`sitl params | head`): stdout pointed at devnull so the
    interpreter's flush at exit does not raise again (the recipe of Python's signal
    documentation); the exit status to return."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return 1
