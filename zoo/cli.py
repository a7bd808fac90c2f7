"""What the zoo's commands share on their command lines: argparse with a one-line error, and ``k:v`` arguments."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any, NoReturn


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (``error: ...``, exit status 2)."""

    def error(self, message: str) -> NoReturn:
        print(f"error: {message}", file=sys.stderr)
        sys.exit(2)


class StoreDict(argparse.Action):
    """``k:v k2:v2`` -> ``{k: v, k2: v2}``; values read as Python literals where they are, as text otherwise."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option_string: str | None = None) -> None:
        from zoo.hyperparams import parse_cli_value  # torch and SB3: not for a command that only reads k:v

        out = {}
        for item in values:
            key, sep, value = item.partition(":")
            if not sep or not key:
                parser.error(f"argument {option_string}: expected key:value, got {item!r}")
            out[key] = parse_cli_value(value)
        setattr(namespace, self.dest, out)


def exit_status(command: Callable[[], Any], *errors: type[Exception]) -> int:
    """A command's exit status: 0 once ``command()`` returns, 2 with its one-line ``error: ...`` if it raises one
    of ``errors`` (what the user gave is wrong, ``zoo.hyperparams.UsageError`` for one; anything else is a bug, and
    its traceback is shown)."""
    try:
        command()
    except errors as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0
