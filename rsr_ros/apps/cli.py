"""The ``rsr`` command line (also ``python -m rsr_ros``).

Each subcommand lives in ``rsr_ros/apps/commands/<name>.py`` and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``; a name in
COMMANDS without its module is an ImportError.  Only the module of the command being run
is imported (``rsr --help`` lists the one-line helps of COMMANDS without importing any), so
a command starts without loading what the others need.
Errors derived from :class:`rsr_ros.errors.RsrError` become one line on stderr and
their exit code (2 for bad input, 1 for unrealizable or failed verification).
"""
from __future__ import annotations

import argparse
import importlib
import sys

from rsr_ros.errors import RsrError

#: Subcommand modules under rsr_ros.apps.commands, in help order, with the one-line help
#: ``rsr --help`` shows (each module's ``register`` gives its parser the same help:
#: test_cli checks).
COMMANDS = {
    'synth': 'synthesize verified strategies into a bundle',
    'optimum': 'exact C*(p) by re-synthesis',
    'table': 'Table I: bounds and C*(p) at query points',
    'partition': 'plot S_i and the dominance regions on the simplex',
    'verify': 'model-check the strategies and the switched loop',
    'cover': 'coverage certificate, ε_min, candidate expansion',
    'demo': 'the main job: bundle, then the closed-loop run',
    'replay': 'check a run log reproduces, or re-publish it',
    'info': 'summarise an MCAP log',
    'calibrate': 'fit the battery model to a recorded run',
    'campaign': 'fault campaign: the runtime under injected faults',
    'uam': 'UAM hub experiment (Fig. 4): delays of four policies',
    'realizable': 'decide realizability of a slugs GR(1) spec',
    'strategy': 'export a checked explicit strategy of a slugs spec',
    'bench': 'run benchmarks into bench/results.json',
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit 2, like every other bad input
        self.exit(2, f'{self.prog}: error: {message}\n')


def build_parser(load=None) -> argparse.ArgumentParser:
    """The ``rsr`` parser; the commands in ``load`` (default: all) get their real parsers
    from their modules, the others a stand-in with their help that parses nothing."""
    parser = _Parser(prog='rsr', description='Near-optimal reactive synthesis with runtime '
                     'information: synthesize, verify, run and replay switched GR(1) strategies.')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)
    load = set(COMMANDS if load is None else load)
    for name, text in COMMANDS.items():
        if name in load:
            importlib.import_module(f'rsr_ros.apps.commands.{name}').register(sub)
        else:
            sub.add_parser(name, help=text, add_help=False)
    return parser


def chosen(argv: list[str]) -> str | None:
    """The command ``argv`` runs: its first word that is not an option (None: none)."""
    return next((word for word in argv if not word.startswith('-')), None)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    name = chosen(argv)
    args = build_parser([name] if name in COMMANDS else []).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RsrError as exc:
        print(f'rsr {args.command}: error: {exc}', file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
