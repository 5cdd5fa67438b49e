"""``rsr info``: topics, types, counts and duration of an MCAP log, like ``ros2 bag info``."""
from __future__ import annotations

import json


def register(sub) -> None:
    p = sub.add_parser('info', help='summarise an MCAP log', description=__doc__.splitlines()[0])
    p.add_argument('path', help='run.mcap or a bag directory')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p.set_defaults(func=run)


def run(args) -> int:
    # heavy (numpy, the games, rich): imported when the command runs, not for --help
    from rsr_ros.apps.console import console
    from rsr_ros.logs.reader import format_summary, summary
    info = summary(args.path)
    print(json.dumps(info, indent=2) if args.json else format_summary(info))
    if info['recovered']:
        console.print(f'[yellow]warning: {info["path"]} was not finalised; recovered '
                      f'{info["message_count"]} messages up to byte {info["stopped_at"]}[/]')
    return 0
