"""The command's argument parser: a mistyped word is reported by the sub-command it belongs to,
with the closest word that exists (argparse alone reports an unknown option of ``plan`` with the
top-level usage and no hint)."""
from __future__ import annotations

import argparse
import difflib


def closest(word: str, known) -> str | None:
    """The known word nearest to ``word`` when one is near enough to be the one meant, else None."""
    found = difflib.get_close_matches(word, sorted(known), n=1, cutoff=0.6)
    return found[0] if found else None


def _options(parser: argparse.ArgumentParser) -> list[str]:
    return [name for action in parser._actions for name in action.option_strings if name.startswith("--")]


def unrecognized(parser: argparse.ArgumentParser, extras: list[str]) -> str:
    """``unrecognized arguments: ...`` with ``did you mean --x?`` for each misspelt option."""
    hints = []
    for word in extras:
        if word.startswith("--"):
            match = closest(word.split("=", 1)[0], _options(parser))
            if match is not None and match not in hints:
                hints.append(match)
    text = "unrecognized arguments: " + " ".join(extras)
    return text + "".join(f"; did you mean {hint}?" for hint in hints)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose sub-commands report their own mistakes, with suggestions."""

    def parse_args(self, args=None, namespace=None):
        namespace, extras = self.parse_known_args(args, namespace)
        if extras:
            parser = self._chosen(namespace) or self
            parser.error(unrecognized(parser, extras))
        return namespace

    def _chosen(self, namespace) -> argparse.ArgumentParser | None:
        """The sub-command parser that read ``namespace``, if this parser has sub-commands."""
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                return action.choices.get(getattr(namespace, action.dest, None))
        return None

    def error(self, message: str):
        """Exit 2 with this parser's usage on one line (``[options]`` for the options; ``--help``
        lists them) and the message: the mistake stays in view beside the command it belongs to."""
        formatter = self._get_formatter()
        formatter.add_usage(None, self._get_positional_actions(), [], prefix="")
        positionals = formatter.format_help().strip()[len(self.prog):]
        self.exit(2, f"usage: {self.prog} [options]{positionals} (--help lists them)\n"
                     f"{self.prog}: error: {message}\n")

    def _check_value(self, action, value):
        if action.choices is not None and value not in action.choices:
            match = closest(str(value), map(str, action.choices))
            hint = f"; did you mean {match}?" if match is not None else ""
            choices = ", ".join(map(repr, action.choices))
            raise argparse.ArgumentError(action, f"invalid choice: {value!r} (choose from {choices}){hint}")
