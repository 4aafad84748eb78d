"""The ``wrbus`` command: one entry point, one subcommand per job.

Every subcommand is a thin layer over a library function; ``main(argv)`` is testable and returns
the exit status. Bad input (:class:`~wrbus_opt.errors.InputError`) prints one line to stderr and
returns 2, without a traceback.

The subcommands live in ``data_commands``, ``energy_commands``, ``simulate_commands`` and
``optimise_commands`` (each parses and prints; the work is in the library); ``common`` holds what
they share.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from wrbus_opt import __version__
from wrbus_opt.cli import common
from wrbus_opt.cli.common import Parser, require_default
from wrbus_opt.cli.data_commands import register_gtfs, register_instance, register_weather
from wrbus_opt.cli.energy_commands import register_energy
from wrbus_opt.cli.optimise_commands import register_optimise
from wrbus_opt.cli.simulate_commands import register_simulate
from wrbus_opt.errors import InputError

EXTRA_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []
"""Registration functions of further subcommands (plug-ins); each is called with the
subparsers after the built-in ones."""


def build_parser() -> argparse.ArgumentParser:
    """The full ``wrbus`` argument parser."""
    parser = Parser(prog="wrbus", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"wrbus_opt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for register in (register_instance, register_weather, register_gtfs, register_energy,
                     register_simulate, register_optimise, *EXTRA_COMMANDS):  # fmt: skip
        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``wrbus`` with ``argv``; return the exit status (2 on bad input)."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        args.given = common.given_options(parser, argv)
        if hasattr(args, "dir"):
            require_default(args.dir, common.DEFAULT_INSTANCE, "instance.toml",
                            "default instance", "DIR")  # fmt: skip
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"wrbus: error: {exc.one_line()}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("wrbus: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `wrbus instance check DIR --json | head`
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
