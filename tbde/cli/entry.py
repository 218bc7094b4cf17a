"""The four console scripts. Each imports its command inside a guard, so that Ctrl-C at any moment, even
while torch is still loading, ends the command with one line instead of a traceback."""

from __future__ import annotations

import importlib
import sys


def _run(module: str, command: str) -> None:
    try:
        from tbde.cli.configs import check_group_picks

        try:
            check_group_picks(sys.argv[1:])
        except ValueError as err:
            print(f"{command}: {err}", file=sys.stderr)
            sys.exit(2)
        importlib.import_module(f"tbde.cli.{module}").main()
    except KeyboardInterrupt:
        print(f"\n{command}: interrupted", file=sys.stderr)
        sys.exit(130)


def explore() -> None:
    _run("explore", "tbde-explore")


def evaluate() -> None:
    _run("evaluate", "tbde-eval")


def train() -> None:
    _run("train", "tbde-train")


def sim() -> None:
    _run("sim", "tbde-sim")
