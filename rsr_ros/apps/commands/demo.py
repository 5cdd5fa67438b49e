"""``rsr demo``: the main job. Synthesize the bundle if stale and print its summary,
then run the closed loop (sim, belief, switcher, recorder) and the comparison of the policies
(switching, fixed, re-synthesis, switching + runtime library, oracle) on the same seed, humans
and miss draws.
"""
from __future__ import annotations

import argparse
import os
import re

from rsr_ros.errors import UsageError

#: The closed loop's game (rsr_ros.apps.loop.engine.DEMO_DOMAIN; not imported here so
#: that ``rsr --help`` stays light).
DEMO_DOMAIN = 'service_robot_robust'
#: A run id is one plain folder name: the run is written under --runs-dir and nowhere else.
RUN_ID = re.compile(r'^[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}$')


def run_id(text: str) -> str:
    """``--run-id``: a plain folder name (no separator, not ``..``), else a usage error."""
    if not RUN_ID.match(text) or text in (os.curdir, os.pardir):
        raise argparse.ArgumentTypeError(
            f'{text!r} must be one folder name of letters, digits, _ . - (it is created '
            f'under --runs-dir)')
    return text


def register(sub) -> None:
    p = sub.add_parser('demo', help='the main job: bundle, then the closed-loop run',
                       description=__doc__.splitlines()[0])
    p.add_argument('--domain', default=DEMO_DOMAIN, choices=(DEMO_DOMAIN,),
                   help='the closed loop is the service robot with sensing misses, reserve '
                        'and idle drain (docs/service_robot.md; UAM: rsr uam)')
    p.add_argument('--rounds', type=int, default=30, help='rounds of the closed loop')
    p.add_argument('--seed', type=int, default=1)
    p.add_argument('--only', choices=('loop', 'compare'),
                   help='only the closed loop, or only the in-process comparison of the '
                        'policies (default: both)')
    p.add_argument('--in-process', action='store_true',
                   help='run the loop in one process (no ROS) instead of four ROS nodes')
    p.add_argument('--rtf', type=float, default=None,
                   help='free-running at this sim_node real_time_factor (default: lock-step, '
                        'as fast as the loop consumes; docs/demo.md)')
    for what in ('abort', 'detour', 'stall'):
        p.add_argument(f'--fail-{what}', type=float, default=None, metavar='P',
                       help=f'P(an injected navigation {what}) per goal in the ROS loop '
                            f"(sim_node's planner navigator; default none)")
    p.add_argument('--no-loop', action='store_true', help='only the bundle summary')
    p.add_argument('--runs-dir', default='runs')
    p.add_argument('--run-id', default=None, type=run_id,
                   help='folder name under --runs-dir (default: the time and seed)')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # heavy (numpy, the games, rich): imported when the command runs, not for --help
    from rsr_ros import domains
    from rsr_ros.apps.console import console, print_bundle_summary
    from rsr_ros.apps.loop.compare import nav_faults
    from rsr_ros.bundle import format as bundles
    from rsr_ros.domains.synthesis import is_stale
    nav_faults(args)                # bad failure rates: one line, before any synthesis
    domain = domains.get(args.domain)
    path = bundles.default_path(args.domain)
    reason = is_stale(domain, path)
    if reason:
        console.print(f'{path}: {reason}; synthesizing')
        with console.status('synthesizing'):
            bundles.save(path, domain.build_bundle())
    print_bundle_summary(bundles.load(path))
    if args.no_loop:
        return 0
    if args.rounds < 1:
        raise UsageError(f'--rounds must be >= 1, got {args.rounds}')
    from rsr_ros.apps.loop.compare import run_demo
    return run_demo(args)
