"""sim_node's parameters: the table (name → default and descriptor), their range check,
and the simulator they build (docs/sim.md tables them)."""
from __future__ import annotations

import math

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor

from rsr_ros.errors import ConfigError
from rsr_ros.nodes import param_paths
from rsr_ros.nodes.lock_step import MODES as LOCK_STEP_MODES
from rsr_ros.sim.config import NAVIGATION_MODES, SimConfig
from rsr_ros.sim.simulation import Simulation


def _unit(description: str, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, read_only=read_only,
                               floating_point_range=[FloatingPointRange(
                                   from_value=0.0, to_value=1.0, step=0.0)])


#: name → (default, descriptor).  Read-only ones shape the world and are fixed at start.
PARAMETERS = {
    'seed': (0, ParameterDescriptor(description='seed of every random draw', read_only=True)),
    'config': ('', ParameterDescriptor(
        description='path of service_robot.yaml; empty = packaged config; ~ expanded, '
                    'relative to the current directory', read_only=True)),
    'schedule': ('', ParameterDescriptor(
        description='YAML list of {from_round, p}: true distribution of the human per '
                    'round; empty = uniform', read_only=True)),
    'time_step': (0.02, ParameterDescriptor(
        description='simulated seconds per physics step (0, 0.1]', read_only=True)),
    'real_time_factor': (0.0, ParameterDescriptor(
        description='simulated seconds per wall second; 0 = as fast as possible')),
    'publish_rate': (20.0, ParameterDescriptor(
        description='Hz of simulated time for odom, battery and clock')),
    'missed_detection': (0.05, _unit('P(not seen | human in view)')),
    'false_alarm': (0.02, _unit('P(seen | human not in view)')),
    'sensing_range': (4.0, ParameterDescriptor(description='metres, > 0')),
    'navigation_mode': ('planner', ParameterDescriptor(
        description='planner: plan through free space to the exact goal (Nav2-like); '
                    "waypoints: follow the floor plan's waypoint graph to the goal's "
                    'nearest waypoint', read_only=True)),
    'fail_abort': (0.0, _unit('P(injected abort) per goal, planner mode', read_only=True)),
    'fail_detour': (0.0, _unit('P(injected detour) per goal, planner mode', read_only=True)),
    'fail_stall': (0.0, _unit('P(injected stall) per goal, planner mode', read_only=True)),
    'stall_duration': (5.0, ParameterDescriptor(
        description='simulated seconds an injected stall lasts, >= 0', read_only=True)),
    'scan_rate': (5.0, ParameterDescriptor(
        description="Hz of simulated time of /scan (and of the planner's obstacle "
                    'updates); 0 = no laser', read_only=True)),
    'cmd_vel_timeout': (0.5, ParameterDescriptor(
        description='simulated seconds a cmd_vel message drives the robot; then the '
                    'navigator takes over again')),
    'odom_frame': ('odom', ParameterDescriptor(
        description='frame_id of odom (REP 105: odom; map for a consumer that needs a '
                    'map-frame Odometry)', read_only=True)),
    'wait_for_subscribers': ('', ParameterDescriptor(
        description='"topic:count,..." — hold simulated time at 0 (publishing only /clock) '
                    'until each topic has that many subscribers in the graph, so a recorder '
                    'sees the run from its first message; empty = start at once',
        read_only=True)),
    'lock_step': (False, ParameterDescriptor(
        description='lock-step with switcher_node and belief_node on /lock_step: hold where '
                    'an output could make them act until they have acknowledged it '
                    '(decisions independent of CPU load; real_time_factor is then ignored: '
                    'as fast as the loop consumes)', read_only=True)),
    'stop_after_sightings': (0, ParameterDescriptor(
        description='stop the simulation (no further steps or outputs) once this many '
                    'sightings of the human were published, so that a run of N rounds '
                    'ends at the same step however fast it ran; 0 = never',
        read_only=True)),
    'lock_step_mode': ('horizon', ParameterDescriptor(
        description="horizon: hold only at outputs that meet a consumer's horizon; step: "
                    'hold at every output (the per-step reference, slower)',
        read_only=True)),
}


def parse_waits(text: str) -> list[tuple[str, int]]:
    """``"/odom:2,/decision:1"`` → [('/odom', 2), ('/decision', 1)]; ConfigError if malformed."""
    waits = []
    for item in filter(None, (x.strip() for x in text.split(','))):
        topic, _, count = item.rpartition(':')
        if not topic or not count.isdigit():
            raise ConfigError(f'wait_for_subscribers: {item!r} is not "topic:count"')
        waits.append((topic, int(count)))
    return waits


def check_parameters(values: dict) -> None:
    """Raise ConfigError naming the parameter when ``values`` are out of range (the schedule
    needs the candidate rooms: it is checked by make_sim and the on-set callback); a
    ``config`` that is not a readable file is named (:mod:`rsr_ros.nodes.param_paths`)."""
    param_paths.input_file('config', values['config'])
    rtf, rate = values['real_time_factor'], values['publish_rate']
    if not (0.0 <= rtf < math.inf):
        raise ConfigError(f'real_time_factor must be a finite number >= 0, got {rtf!r}')
    if not (0.0 < rate < math.inf):
        raise ConfigError(f'publish_rate must be a finite number > 0 Hz, got {rate!r}')
    for name in ('missed_detection', 'false_alarm'):
        if not 0.0 <= values[name] <= 1.0:
            raise ConfigError(f'{name} must be a probability in [0, 1], got {values[name]!r}')
    if not values['sensing_range'] > 0.0:
        raise ConfigError(f'sensing_range must be > 0 m, got {values["sensing_range"]!r}')
    if values['navigation_mode'] not in NAVIGATION_MODES:
        raise ConfigError(f'navigation_mode must be one of {NAVIGATION_MODES}, got '
                          f'{values["navigation_mode"]!r}')
    if not 0.0 < values['cmd_vel_timeout'] < math.inf:
        raise ConfigError(f'cmd_vel_timeout must be a finite number > 0 s, got '
                          f'{values["cmd_vel_timeout"]!r}')
    if not values['odom_frame'].strip():
        raise ConfigError('odom_frame must not be empty')
    parse_waits(values['wait_for_subscribers'])
    if values['stop_after_sightings'] < 0:
        raise ConfigError(f'stop_after_sightings must be >= 0, got '
                          f'{values["stop_after_sightings"]!r}')
    if values['lock_step_mode'] not in LOCK_STEP_MODES:
        raise ConfigError(f'lock_step_mode must be one of {LOCK_STEP_MODES}, got '
                          f'{values["lock_step_mode"]!r}')


def make_sim(values: dict) -> Simulation:
    """The core simulator from node parameters (ConfigError names a bad one)."""
    cfg = SimConfig.load(param_paths.resolve(values['config']) or None,
                         time_step=values['time_step'],
                         missed_detection=values['missed_detection'],
                         false_alarm=values['false_alarm'],
                         sensing_range=values['sensing_range'],
                         navigation=values['navigation_mode'],
                         fail_abort=values['fail_abort'], fail_detour=values['fail_detour'],
                         fail_stall=values['fail_stall'],
                         stall_duration=values['stall_duration'],
                         scan_rate=values['scan_rate'])
    if values['schedule']:
        cfg = cfg.with_sim(schedule=values['schedule'])
    return Simulation(cfg, values['seed'])
