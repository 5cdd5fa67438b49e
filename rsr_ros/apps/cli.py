"""The ``rsr`` command line (also ``python -m rsr_ros``).

Each subcommand lives in ``rsr_ros/apps/commands/<name>.py`` and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``; a name in
COMMANDS without its module is an ImportError.
Errors derived from :class:`rsr_ros.errors.RsrError` become one line on stderr and
their exit code (2 for bad input, 1 for unrealizable or failed verification).
"""
from __future__ import annotations

import argparse
import importlib
import sys

from rsr_ros.errors import RsrError

#: Subcommand modules under rsr_ros.apps.commands, in help order.
COMMANDS = ('synth', 'optimum', 'table', 'partition', 'verify', 'cover', 'demo',
            'replay', 'info', 'calibrate', 'campaign', 'uam', 'realizable', 'strategy',
            'bench')


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit 2, like every other bad input
        self.exit(2, f'{self.prog}: error: {message}\n')


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog='rsr', description='Near-optimal reactive synthesis with runtime '
                     'information: synthesize, verify, run and replay switched GR(1) strategies.')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f'rsr_ros.apps.commands.{name}').register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RsrError as exc:
        print(f'rsr {args.command}: error: {exc}', file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
