"""switcher_node's parameters: the table (name → default and descriptor) and the range
check that the start-up values and every set must pass (docs/ros.md tables them)."""
from __future__ import annotations

import math

from rcl_interfaces.msg import ParameterDescriptor

from rsr_ros.errors import BundleError, ConfigError
from rsr_ros.nodes.goal_output import GOAL_ATTEMPTS, GOAL_OUTPUTS
from rsr_ros.nodes.param_paths import input_file
from rsr_ros.runtime.battery import BATTERY_TIMEOUT, STAMP_TOLERANCE
from rsr_ros.runtime.belief_gate import BELIEF_TIMEOUT
from rsr_ros.runtime.library import DETERMINISTIC, FREE, LibrarySettings, MODES
from rsr_ros.runtime.mission import ARRIVAL_TOLERANCE
from rsr_ros.runtime.monitor import BREACH_TOLERANCE
from rsr_ros.runtime.worker import DEFAULT_TIME_LIMIT_S

#: The library's defaults (rsr_ros.runtime.library.LibrarySettings).
_LIBRARY = LibrarySettings()
#: Steady (wall) seconds between two polls of the library's worker: an outcome is taken at
#: most this late (a deterministic hold lasts the synthesis plus at most this).
LIBRARY_POLL_S = 0.05

#: Where the pose comes from (REP 105): ``amcl`` PoseWithCovarianceStamped on ``amcl_pose``
#: in ``frame_id``; ``odom`` nav_msgs/Odometry on ``odom`` in ``odom_frame`` (moved into
#: ``frame_id`` by the fixed ``map_to_odom`` transform) or already in ``frame_id``; ``map``
#: Odometry on ``odom`` in ``frame_id`` (a map-frame pose source remapped onto ``odom``).
POSE_SOURCES = ('amcl', 'odom', 'map')

#: name → (default, descriptor).  ``use_sim_time`` is rclpy's own parameter.
PARAMETERS = {
    'bundle': ('', ParameterDescriptor(
        description='strategy bundle JSON; empty = share/rsr_ros/strategies/service_robot/'
                    'bundle.json (rsr_ros.bundle.format.default_path); ~ expanded, relative '
                    'to the current directory', read_only=True)),
    'config': ('', ParameterDescriptor(
        description='domain config service_robot.yaml; empty = the packaged one; ~ '
                    'expanded, relative to the current directory', read_only=True)),
    'belief_timeout': (BELIEF_TIMEOUT, ParameterDescriptor(
        description='s; a belief older than this counts as absent (0 = never)')),
    'arrival_tolerance': (ARRIVAL_TOLERANCE, ParameterDescriptor(
        description='m; the robot is at a waypoint within this distance (> 0)')),
    'battery_timeout': (BATTERY_TIMEOUT, ParameterDescriptor(
        description='s; a battery reading older than this counts as absent (> 0)')),
    'stamp_tolerance': (STAMP_TOLERANCE, ParameterDescriptor(
        description="s; a battery reading stamped further ahead of the node's clock is "
                    'rejected (clock skew, /clock arriving after the reading; >= 0)')),
    'full_reading': (100.0, ParameterDescriptor(
        description='percent a full battery reports (robots that never report 100 %); '
                    'readings at or above it count as full', read_only=True)),
    'breach_tolerance': (BREACH_TOLERANCE, ParameterDescriptor(
        description="percent the measured battery may be below the game's level at a "
                    'completed move (>= 0, below one level)', read_only=True)),
    'restore_on_start': (True, ParameterDescriptor(
        description='a (re)started switcher anchors the game state to the first pose and '
                    'battery reading (nearest waypoint, measured level, knowledge reset) '
                    'unless the robot is docked and full; false: assume the round start',
        read_only=True)),
    'frame_id': ('map', ParameterDescriptor(
        description='frame of the floor plan: goals are stamped with it, poses must be in '
                    'it (or in odom_frame with pose_source odom)')),
    'pose_source': ('amcl', ParameterDescriptor(
        description='amcl: PoseWithCovarianceStamped on amcl_pose (map frame); odom: '
                    'Odometry on odom in odom_frame, map_to_odom applied; map: Odometry on '
                    'odom in frame_id', read_only=True)),
    'odom_frame': ('odom', ParameterDescriptor(
        description='frame of odom poses with pose_source odom (REP 105)', read_only=True)),
    'map_to_odom': ([0.0, 0.0, 0.0], ParameterDescriptor(
        description='[x m, y m, yaw rad]: the fixed pose of odom_frame in frame_id '
                    '(pose_source odom)', read_only=True)),
    'autostart': (True, ParameterDescriptor(
        description='configure and activate at start (as nav2_lifecycle_manager autostart); '
                    'false: wait for lifecycle transitions (ros2 lifecycle set ...)',
        read_only=True)),
    'goal_period': (5.0, ParameterDescriptor(
        description='wall s between re-sends of the current goal (a navigator that missed '
                    'it, a volatile goal_pose subscriber); 0 = only on change, new '
                    'subscribers, aborts and overdue arrivals')),
    'goal_output': ('topic', ParameterDescriptor(
        description='topic: PoseStamped on goal_pose (any navigator); action: Nav2 '
                    'NavigateToPose goals on navigate_to_pose (needs nav2_msgs)',
        read_only=True)),
    'action_server_timeout': (5.0, ParameterDescriptor(
        description='wall s activate waits for the NavigateToPose server (goal_output '
                    'action; 0 = do not wait); a goal waits until the server is there',
        read_only=True)),
    'goal_attempts': (GOAL_ATTEMPTS, ParameterDescriptor(
        description='goals of one room goal that may end aborted or canceled in a row before '
                    'the switcher gives up (ERROR diagnostic, no re-send until the goal '
                    'changes); >= 1', read_only=True)),
    'lock_step': (False, ParameterDescriptor(
        description='with a lock-stepped sim_node: handle the inputs in the order of the '
                    'simulator at their own stamps and acknowledge them on /lock_step with '
                    'the goal and the horizon of the runtime (docs/demo.md "Lock-step")',
        read_only=True)),
    'library': (False, ParameterDescriptor(
        description='the runtime strategy library: request rho_p from a background worker '
                    'where the certified gap at p exceeds library_gap_threshold, adopt it at '
                    'a legal switching point (docs/switching.md "The strategy library")',
        read_only=True)),
    'library_mode': (FREE, ParameterDescriptor(
        description=f'{FREE}: a strategy is adopted when it is ready (a robot never waits); '
                    f'{DETERMINISTIC}: at the first legal switching point after its request, '
                    'the switcher holding its inputs until the worker answers (needs '
                    'lock_step)', read_only=True)),
    'library_gap_threshold': (_LIBRARY.gap_threshold, ParameterDescriptor(
        description='request rho_p where the certified relative gap (upper - lower) / upper '
                    'at p exceeds this (>= 0)', read_only=True)),
    'library_cap': (_LIBRARY.cap, ParameterDescriptor(
        description='strategies held at most, offline ones included (>= the bundle); '
                    'over it the least recently active learned one is evicted',
        read_only=True)),
    'library_time_limit': (DEFAULT_TIME_LIMIT_S, ParameterDescriptor(
        description='s one synthesis may take before the worker is killed and the request '
                    'fails (the robot plays on with the strategies held; > 0)',
        read_only=True)),
    'behavior_tree': ('', ParameterDescriptor(
        description="NavigateToPose goal's behavior_tree (goal_output action); empty = "
                    "bt_navigator's default", read_only=True)),
}


def check_parameters(values: dict) -> None:
    """Raise ConfigError naming the parameter when a value is out of range (``bundle``
    and ``config`` are checked at configure: the switcher's ``input_files``)."""
    t, tol = values['belief_timeout'], values['arrival_tolerance']
    if not 0.0 <= t < math.inf:
        raise ConfigError(f'belief_timeout must be a finite number >= 0 s, got {t!r}')
    if not 0.0 < tol < math.inf:
        raise ConfigError(f'arrival_tolerance must be a finite number > 0 m, got {tol!r}')
    if not 0.0 < values['battery_timeout'] < math.inf:
        raise ConfigError(f'battery_timeout must be a finite number > 0 s, got '
                          f'{values["battery_timeout"]!r}')
    if not 0.0 <= values['stamp_tolerance'] < math.inf:
        raise ConfigError(f'stamp_tolerance must be a finite number >= 0 s, got '
                          f'{values["stamp_tolerance"]!r}')
    if not 0.0 < values['full_reading'] <= 100.0:
        raise ConfigError(f'full_reading must be in (0, 100] %, got {values["full_reading"]!r}')
    if not 0.0 <= values['breach_tolerance'] < math.inf:
        raise ConfigError(f'breach_tolerance must be a finite number >= 0 %, got '
                          f'{values["breach_tolerance"]!r}')
    if not values['frame_id'].strip():
        raise ConfigError('frame_id must not be empty')
    if values['pose_source'] not in POSE_SOURCES:
        raise ConfigError(f'pose_source must be one of {", ".join(POSE_SOURCES)}, got '
                          f'{values["pose_source"]!r}')
    tf = list(values['map_to_odom'])
    if len(tf) != 3 or not all(isinstance(v, float) and math.isfinite(v) for v in tf):
        raise ConfigError(f'map_to_odom must be three finite doubles [x, y, yaw], got {tf!r}')
    if not 0.0 <= values['goal_period'] < math.inf:
        raise ConfigError(f'goal_period must be a finite number >= 0 s, got '
                          f'{values["goal_period"]!r}')
    if values['goal_output'] not in GOAL_OUTPUTS:
        raise ConfigError(f'goal_output must be one of {", ".join(GOAL_OUTPUTS)}, got '
                          f'{values["goal_output"]!r}')
    if values['goal_attempts'] < 1:
        raise ConfigError(f'goal_attempts must be >= 1, got {values["goal_attempts"]!r}')
    if not 0.0 <= values['action_server_timeout'] < math.inf:
        raise ConfigError(f'action_server_timeout must be a finite number >= 0 s, got '
                          f'{values["action_server_timeout"]!r}')
    if values['library_mode'] not in MODES:
        raise ConfigError(f'library_mode must be one of {", ".join(MODES)}, got '
                          f'{values["library_mode"]!r}')
    if values['library'] and values['library_mode'] == DETERMINISTIC and not values['lock_step']:
        raise ConfigError('library_mode deterministic needs lock_step true (the switcher '
                          'holds its ordered inputs while a strategy is due); use free')
    if not 0.0 <= values['library_gap_threshold'] < math.inf:
        raise ConfigError(f'library_gap_threshold must be a finite number >= 0, got '
                          f'{values["library_gap_threshold"]!r}')
    if values['library_cap'] < 1:
        raise ConfigError(f'library_cap must be >= 1, got {values["library_cap"]!r}')
    if not 0.0 < values['library_time_limit'] < math.inf:
        raise ConfigError(f'library_time_limit must be a finite number > 0 s, got '
                          f'{values["library_time_limit"]!r}')


def input_files(values: dict) -> tuple[str | None, str | None]:
    """(bundle, config) of the parameters, resolved and checked (None: the packaged one);
    at configure, not at start, so a lifecycle manager may configure once they exist."""
    return (input_file('bundle', values['bundle'], BundleError,
                       'no such bundle (run `rsr synth` first)') or None,
            input_file('config', values['config']) or None)


def library_settings(values: dict) -> LibrarySettings | None:
    """The runtime library's settings of the ``library*`` parameters (None: off)."""
    if not values['library']:
        return None
    return LibrarySettings(mode=values['library_mode'],
                           gap_threshold=float(values['library_gap_threshold']),
                           cap=int(values['library_cap']),
                           time_limit=float(values['library_time_limit']))
