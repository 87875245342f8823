"""The plan options a request carries: the ``plan`` command's own options, by their names.

A request's ``options`` is a JSON object whose keys are the option names of ``cadgrasp plan``
with underscores (``density``, ``material``, ``spacing``, ``no_cluster``, ``up``, ``time_limit``...;
``KEYS``) and whose values are what the option takes (a flag: true or false). The server parses
them with the command's own parser, so a value means, and is refused with, exactly what it means
on the command line.
"""
from __future__ import annotations

import argparse

from cadgrasp.cli.common import add_plan_options, add_time_limit
from cadgrasp.core.errors import InputError

#: Options a request does not carry as options: a part is planned as one (no ``--per-solid``), and
#: the tools come as files or catalogue names of their own.
NOT_SERVED = {"per_solid", "tools"}


class _Refusing(argparse.ArgumentParser):
    """A parser that raises InputError instead of printing usage and exiting."""

    def error(self, message):
        raise InputError(message)


def _parser() -> argparse.ArgumentParser:
    parser = _Refusing(prog="cadgrasp plan", add_help=False, exit_on_error=False)
    add_time_limit(parser)
    add_plan_options(parser)
    return parser


def _actions() -> dict:
    return {action.dest: action for action in _parser()._actions if action.dest not in NOT_SERVED}


KEYS = sorted(_actions())


def to_request(args) -> dict:
    """The ``options`` of a request for the parsed ``plan`` arguments ``args`` (the values that
    differ from the defaults)."""
    defaults = vars(_parser().parse_args([]))
    return {key: getattr(args, key) for key in KEYS if getattr(args, key) != defaults[key]}


def from_request(options: dict) -> argparse.Namespace:
    """The parsed ``plan`` arguments of a request's ``options``; InputError for an unknown name or
    a value the command would refuse."""
    if not isinstance(options, dict):
        raise InputError("options must be a JSON object of plan options")
    actions = _actions()
    unknown = sorted(set(options) - set(actions))
    if unknown:
        raise InputError(f"unknown plan option {', '.join(map(repr, unknown))}; known: {', '.join(KEYS)}")
    argv = []
    for key, value in options.items():
        action, flag = actions[key], actions[key].option_strings[-1]
        if action.nargs == 0:  # a flag: true or false
            if not isinstance(value, bool):
                raise InputError(f"{key} must be true or false, got {value!r}")
            argv += [flag] if value else []
        elif value is not None:
            if isinstance(value, (list, tuple)):
                value = ",".join(map(repr, value))
            argv += [f"{flag}={value}"]
    try:
        return _parser().parse_args(argv)
    except argparse.ArgumentError as error:
        raise InputError(str(error)) from None
