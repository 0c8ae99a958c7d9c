"""The `locomotion` command. Each subcommand lives in its own module here and registers its parser.

Errors from bad input are one line (no traceback unless --debug) and exit with code 2. train, play,
eval, export, bench, replay, ablate and terrain check their input before they import Warp's kernels,
rsl_rl or onnx (about 5 s on a 2-core machine), so bad input is answered without that wait.
A closed stdout pipe (`locomotion list | head`) ends the command quietly, with the exit code of
SIGPIPE.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from typing import NoReturn

from locomotion.cli import (
    ablate,
    bench,
    config,
    evaluate,
    export,
    listing,
    play,
    replay,
    sim2sim,
    terrain,
    train,
)
from locomotion.errors import DeviceError, LearnerDiverged, UserInputError

EXIT_BAD_INPUT = 2
EXIT_BROKEN_PIPE = 128 + 13  # as a shell reports a process that SIGPIPE ended
COMMANDS = (listing, config, train, play, replay, evaluate, export, sim2sim, terrain, ablate, bench)


class OneLineErrorParser(argparse.ArgumentParser):
    """Bad arguments get the one-line error every other bad input gets, without the usage block.
    `add_subparsers` makes the subcommands' parsers of this class too.

    `arguments`, when given, adds the parser's arguments the first time it parses: a subcommand
    whose arguments live in a heavy module pays for its import only when it is the command given."""

    def __init__(self, *args, arguments: Callable[[argparse.ArgumentParser], None] | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self._deferred_arguments = arguments

    def parse_known_args(self, args=None, namespace=None):  # type: ignore[no-untyped-def]  # argparse's
        if self._deferred_arguments is not None:
            add, self._deferred_arguments = self._deferred_arguments, None
            add(self)
        return super().parse_known_args(args, namespace)

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(prog="locomotion", description="Train legged robots to walk in MuJoCo Warp.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in COMMANDS:
        module.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.func(args)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
    except BrokenPipeError:
        # The reader of stdout went away: stop without a word, and point stdout at /dev/null so
        # that the interpreter's own flush at exit does not complain either.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except (UserInputError, DeviceError) as e:
        if args.debug:
            raise
        print(f"locomotion {args.command}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as e:  # a file or folder that cannot be written or read: one line, not a traceback
        if args.debug:
            raise
        print(f"locomotion {args.command}: error: {e}", file=sys.stderr)
        return 1
    except LearnerDiverged as e:
        print(f"locomotion {args.command}: stopped: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\nlocomotion {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0
