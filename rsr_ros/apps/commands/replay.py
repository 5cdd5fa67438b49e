"""``rsr replay LOG``: re-run the switcher core on a recorded run and check every decision.

Exit 0 when every recorded decision is reproduced (then the run is printed and plotted next
to the log: ``summary.json``, ``timeline.png``), 1 at the first divergence (naming the
message and its time), 2 for a file that is not a readable MCAP or in which nothing could
be checked (no recorded decision, goal or strategy).  A truncated or corrupt file is
replayed as far as it is intact, with a warning.  ``--publish`` re-publishes the log on its
original topics with its original timing, like ``ros2 bag play`` (player_node's options;
``--ros-args ...`` at the end goes to rclpy).
"""
from __future__ import annotations

import argparse
import os

from rsr_ros.apps.console import console
from rsr_ros.errors import UsageError
from rsr_ros.logs.playback import add_play_args
from rsr_ros.logs.reader import open_log


def register(sub) -> None:
    p = sub.add_parser('replay', help='check a run log reproduces, or re-publish it',
                       description=__doc__.splitlines()[0])
    p.add_argument('log', help='run.mcap (or a bag directory)')
    p.add_argument('--publish', action='store_true',
                   help='re-publish the log on its topics instead of checking it')
    add_play_args(p.add_argument_group('--publish options'))
    p.add_argument('--out', default=None,
                   help='folder for summary.json / timeline.png (default: next to the log)')
    p.add_argument('--no-plot', action='store_true')
    p.add_argument('--bundle', default=None,
                   help='the bundle the switcher ran (default: the packaged one of the '
                        "log's domain); it must be the one the log names")
    p.add_argument('--config', default=None,
                   help='the domain config the switcher ran (default: the packaged one)')
    p.add_argument('--ros-args', nargs=argparse.REMAINDER, default=None, dest='ros_args',
                   help='the rest goes to rclpy (remaps, parameters) with --publish')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.publish:
        from rsr_ros.nodes.player_node import play   # optional dependency: rclpy
        ros_args = ['rsr', '--ros-args', *args.ros_args] if args.ros_args is not None else None
        return play(args.log, args, ros_args, name='rsr replay')
    if args.ros_args is not None:
        raise UsageError('--ros-args only applies to --publish')
    from rsr_ros.apps.plots import report
    log = open_log(args.log)       # a file that is no log fails here, before the bundle loads
    if not log.intact:
        for _ in log.messages():
            pass
        log.check_readable()
    kw = {'config': args.config}
    if args.bundle is not None:
        from rsr_ros.bundle import format as bundles
        kw['bundle'] = bundles.load(args.bundle)
    summary = report.analyse(args.log, **kw)
    rp = summary['replay']
    if rp['recovered']:
        console.print(f'warning: {args.log} is not intact ({rp["problem"]}); replayed the '
                      'intact part', markup=False)
    if not rp['ok']:
        console.print(f'divergence: {rp["divergence"]}', markup=False)
        return 1
    if not rp['checked']:
        raise UsageError(f'{args.log}: nothing to check: no recorded /decision, /goal or '
                         f'/active_strategy message' + (f' ({rp["problem"]})'
                                                        if rp['problem'] else ''))
    console.print(f'replay: {rp["decisions"]} decisions reproduced ({rp["checked"]} recorded '
                  f'messages checked, mode {rp["mode"]})', markup=False)
    print(report.table(summary))
    if not args.no_plot:
        folder = args.out or os.path.dirname(os.path.abspath(summary['log']))
        js, png = report.write(summary, folder) if args.out else (None, report.plot(
            summary, os.path.join(folder, 'timeline.png')))
        console.print(f'wrote {", ".join(x for x in (js, png) if x)}', markup=False)
    return 0
