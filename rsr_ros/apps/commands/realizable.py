"""``rsr realizable SPEC``: is a slugsin / structured-slugs GR(1) spec realizable?

Solved with the symbolic backend (``rsr_ros.core.symbolic.gr1``, docs/gr1_symbolic.md);
exit 0 when realizable, 1 with the environment's winning initial input when not, 2 on a
bad spec.
"""
from __future__ import annotations

import contextlib
import json
import sys

from rsr_ros.core.symbolic.spec import SymbolicSpec
from rsr_ros.errors import UsageError
from rsr_ros.specs.formats import FORMATS, parser_for

#: --format names → file extension of the parser.
FORMAT_NAMES = {ext.lstrip('.'): ext for ext in FORMATS}
#: Modules dd imports at start-up only for what these commands never call (networkx: dd's
#: graph export ``to_nx``); hidden while the engine is imported, as they are about three
#: quarters of its import time (issue 18: ``rsr realizable`` on a small spec in <= 0.3 s).
UNUSED_BY_DD = ('networkx',)


@contextlib.contextmanager
def hidden(names):
    """``import NAME`` fails inside for the ``names`` not yet imported (a None entry in
    sys.modules, as the import system documents), so an optional import is skipped; after
    it they import as usual."""
    hid = [n for n in names if n not in sys.modules]
    sys.modules.update(dict.fromkeys(hid))
    try:
        yield
    finally:
        for n in hid:
            if n in sys.modules and sys.modules[n] is None:
                del sys.modules[n]


def engine():
    """The symbolic solver ``rsr_ros.core.symbolic.gr1``, imported here rather than at the
    top (dd.cudd is the heavy part of start-up), without what dd loads for UNUSED_BY_DD."""
    with hidden(UNUSED_BY_DD):
        from rsr_ros.core.symbolic import gr1
    return gr1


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
    sol = engine().solve(spec)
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
