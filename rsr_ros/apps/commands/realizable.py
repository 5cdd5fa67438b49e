"""``rsr realizable SPEC``: is a slugsin / structured-slugs GR(1) spec realizable?

Solved with the symbolic backend (``rsr_ros.core.symbolic.gr1``, docs/gr1_symbolic.md);
exit 0 when realizable, 1 with the environment's winning initial input when not, 2 on a
bad spec.
"""
from __future__ import annotations

import json

from rsr_ros.core.symbolic.gr1 import solve
from rsr_ros.core.symbolic.spec import SymbolicSpec
from rsr_ros.errors import UsageError
from rsr_ros.specs.formats import FORMATS, parser_for

#: --format names → file extension of the parser.
FORMAT_NAMES = {ext.lstrip('.'): ext for ext in FORMATS}


def add_spec_args(p) -> None:
    """SPEC and --format (default: by extension), shared with ``rsr strategy``."""
    p.add_argument('spec', help='spec file (.slugsin or .structuredslugs)')
    p.add_argument('--format', choices=sorted(FORMAT_NAMES),
                   help='spec format (default: from the file extension)')


def load_spec(args) -> SymbolicSpec:
    """Parse args.spec with the chosen or extension-detected parser (UsageError if unreadable)."""
    parser = FORMATS[FORMAT_NAMES[args.format]] if args.format else parser_for(args.spec)
    try:
        return parser.load(args.spec)
    except OSError as exc:
        raise UsageError(f'{args.spec}: cannot read spec: {exc.strerror or exc}') from None


def register(sub) -> None:
    p = sub.add_parser('realizable', help='decide realizability of a slugs GR(1) spec',
                       description=__doc__.splitlines()[0])
    add_spec_args(p)
    p.add_argument('--json', action='store_true',
                   help='print {realizable, seconds, variables, winning_states, ...}')
    p.set_defaults(func=run)


def run(args) -> int:
    spec = load_spec(args)
    sol = solve(spec)
    summary = None if sol.realizable else sol.counter_summary()
    if args.json:
        print(json.dumps({'spec': args.spec, 'realizable': sol.realizable,
                          'seconds': round(sol.seconds, 4), 'variables': spec.num_bits,
                          'winning_states': sol.num_winning_states,
                          'states': sol.num_states, 'counter_strategy': summary}))
    elif sol.realizable:
        print(f'realizable ({spec.num_bits} variables, {sol.num_winning_states} of '
              f'{sol.num_states} states winning, {sol.seconds:.3f} s)')
    else:
        print(f'{summary} ({spec.num_bits} variables, {sol.seconds:.3f} s)')
    return 0 if sol.realizable else 1
