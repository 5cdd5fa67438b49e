"""``rsr calibrate RUN``: fit the battery model to a recorded run; per-edge error; reserve."""
from __future__ import annotations

import json


def register(sub) -> None:
    p = sub.add_parser('calibrate', help='fit the battery model to a recorded run',
                       description=__doc__.splitlines()[0])
    p.add_argument('path', help='run.mcap (or a bag directory) with poses and battery')
    p.add_argument('--config', help='service-robot config the game uses (default: packaged)')
    p.add_argument('--json', action='store_true', help='print the result as one JSON object')
    p.set_defaults(func=run)


def run(args) -> int:
    # heavy (numpy, the games, rich): imported when the command runs, not for --help
    from rsr_ros import domains
    from rsr_ros.apps.console import console
    from rsr_ros.logs.calibrate import calibrate
    domain = domains.get('service_robot', args.config)
    cal = calibrate(args.path, domain)
    if args.json:
        out = cal.as_dict()
        out.pop('traversals')
        print(json.dumps(out, allow_nan=True))
        return 0
    b = domain.battery
    console.print(f'fitted from {cal.samples["discharging"]} discharging and '
                  f'{cal.samples["charging"]} charging intervals (config in brackets):')
    charge = 'n/a' if cal.charge_per_second is None else f'{cal.charge_per_second:.4g}'
    console.print(f'  drain_per_metre   {cal.drain_per_metre:.4g} %/m  [{b.drain_per_metre:g}]')
    console.print(f'  drain_per_second  {cal.drain_per_second:.4g} %/s  [{b.drain_per_second:g}]')
    console.print(f'  charge_per_second {charge} %/s  [{b.charge_per_second:g}]')
    for name, st in (('fitted model error |measured − predicted|', cal.model_error),
                     ("game's margin (charged − measured)", cal.game_margin)):
        console.print(f'{name} over {st.n} traversals: median {st.median:.3f} %, '
                      f'p99 {st.p99:.3f} %, max {st.worst:.3f} %')
    console.print(f'worst trip shortfall of the game: {cal.worst_trip_shortfall:.3f} %; '
                  f'recommended battery.reserve: {cal.recommended_reserve:g} %')
    return 0
