"""The command line's parser: ``argparse`` generated from the declarative option tables of
:mod:`agvsmc.report.help` (the controllers' options from their ``Options`` records), with
number-like values glued to their options and a record of which options were given.
"""

from __future__ import annotations

import argparse
import re
from typing import Any, Sequence

from . import __version__
from .validation import parse_assignment, parse_integer, parse_numbers, parse_real

__all__ = ["UsageError", "build_parser", "parse_command_line"]


class UsageError(Exception):
    """A command-line usage error (reported in one line, exit code 2)."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)
        self.commands: dict[str, _Parser] = {}  #: the commands' parsers by name

    def error(self, message: str):  # noqa: D401 - argparse hook
        raise UsageError(message)


def _glue_numbers(argv: Sequence[str]) -> list[str]:
    """``argv`` with a value that starts like a negative number glued to the long option
    before it (``--x0 -1,0,0`` is ``--x0=-1,0,0``: argparse takes only plain ``-1`` for a
    number; no option of agvsmc starts with a digit)."""
    out: list[str] = []
    for token in map(str, argv):
        last = out[-1] if out else ""
        glue = last.startswith("--") and "=" not in last and last != "--" and "--" not in out
        if glue and re.match(r"-\.?[0-9]", token):
            out[-1] = f"{last}={token}"
        else:
            out.append(token)
    return out


def _typed(parse):
    """An argparse type of a :mod:`agvsmc.validation` parser: its message is argparse's."""

    def typed(text: str):
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return typed


def _directory(text: str) -> str:
    if not text.strip():
        raise ValueError("must not be empty")
    return text


#: How each kind of :class:`~agvsmc.report.help.Option` reads its value.
_KINDS = {
    "text": None,
    "number": _typed(parse_real),
    "integer": _typed(parse_integer),
    "directory": _typed(_directory),
    "pose": _typed(lambda text: parse_numbers(text, 3, "X,Y,THETA")),
    "pair": _typed(lambda text: parse_numbers(text, 2, "two numbers A,B")),
    "assignment": _typed(parse_assignment),
    "setting": _typed(lambda text: parse_assignment(text, words=True)),
}


def _declare(p, option, groups: dict) -> None:
    """Add one :class:`~agvsmc.report.help.Option` to ``p``."""
    kw: dict[str, Any] = {"help": option.help}
    if option.kind == "flag":
        kw |= {"action": argparse.BooleanOptionalAction, "default": option.default}
    elif option.kind == "switch":
        kw["action"] = "store_true"
    else:
        kw |= {"type": _KINDS[option.kind], "metavar": option.metavar, "default": option.default}
        kw |= {"action": "append", "default": []} if option.repeat else {}
    kw |= {"required": True} if option.required else {}
    kw |= {"dest": option.dest} if option.dest and not option.positional else {}
    if option.group is not None and option.group not in groups:
        groups[option.group] = p.add_mutually_exclusive_group()
    (groups[option.group] if option.group else p).add_argument(*option.flag.split(), **kw)


def build_parser() -> _Parser:
    """The ``agvsmc`` argument parser (its options: :mod:`agvsmc.report.help`)."""
    from .report import help

    parser = _Parser(
        prog="agvsmc",
        description="Sliding mode trajectory-tracking control of differential-drive AGVs "
        "(Han, Cheng, Xu 2019).",
    )
    parser.add_argument("--version", action="version", version=f"agvsmc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, text in help.COMMANDS.items():
        parser.commands[name] = command = sub.add_parser(
            name,
            help=text.summary,
            description=help.description(name),
            epilog=help.epilog(name),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        groups: dict = {}
        for option in help.command_options(name):
            _declare(command, option, groups)
    return parser


class _Unset(list):
    """The value of an option before the command line gives it (a list, so that an
    ``append`` option can append to it)."""


def _given(parser: _Parser, args, argv: list[str]) -> set:
    """The destinations of the options given on the command line (not defaults): the
    command's arguments parsed again into a namespace where every destination is already
    set (argparse then sets no default), and those still unset are not given."""
    unset = {dest: _Unset() for dest in vars(args) if dest != "command"}
    rest = argv[argv.index(args.command) + 1 :]
    again = parser.commands[args.command].parse_args(rest, argparse.Namespace(**unset))
    return {d for d, v in vars(again).items() if d in unset and (v or not isinstance(v, _Unset))}


def parse_command_line(argv: Sequence[str]) -> argparse.Namespace:
    """The options of ``argv`` (the arguments after the program name), with ``given``: the
    destinations the command line gives (not defaults).

    Parameters
    ----------
    argv : sequence of str
        The arguments.

    Returns
    -------
    argparse.Namespace

    Raises
    ------
    UsageError
        Unknown or malformed options (argparse's message).
    """
    parser = build_parser()
    argv = _glue_numbers(argv)
    args = parser.parse_args(argv)
    args.given = _given(parser, args, argv)
    return args
