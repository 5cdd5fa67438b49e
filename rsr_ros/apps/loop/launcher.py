"""The multi-process ROS loop: sim_node, recorder, belief_node, switcher_node as processes.

Discovery: the processes get ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (a demo stays on
this machine) and the user's ``ROS_DOMAIN_ID`` if one is set — never overridden — else one
of their own (from the pid, 1..100).  The log is never overwritten: a folder that already
holds ``run.mcap`` is refused.  Order:
sim_node (its /clock then runs at time 0), the recorder (``use_sim_time``: everything it
logs has a sim-time stamp; the launcher waits until it has logged the sim's latched map),
then belief_node and switcher_node (``use_sim_time``; under lock-step they take simulated
time from their inputs' stamps instead).  Progress is read from the recorder's own file: it
closes a chunk every ``flush_period``, and :class:`LogTail` counts the ``seen`` observations
in the complete chunks.  After N of them: SIGINT the sim (no new inputs), let the pipeline
drain, SIGINT belief and switcher, then the recorder (it finalises the file); every process
must exit with 0.  No rclpy here.
"""
from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import time

from rsr_ros.bundle import format as bundles
from rsr_ros.domains.config import config_dir as default_dir
from rsr_ros.errors import UsageError
from rsr_ros.runtime import wire

#: nodes.qos.QOS_EVENTS_ENV and nodes.spin.EXECUTOR_ENV (not imported: this module needs
#: no rclpy).
QOS_EVENTS_ENV, EXECUTOR_ENV = 'RSR_ROS_QOS_EVENTS', 'RSR_ROS_EXECUTOR'

#: Simulated seconds per wall second of the free-running loop (``rtf`` given).  The
#: default is lock-step (rsr_ros.nodes.lock_step): sim_node steps on only when switcher_node
#: and belief_node have acknowledged its last outputs, so the decisions and the times to
#: find do not depend on CPU load (docs/demo.md "Lock-step").
REAL_TIME_FACTOR = 20.0
#: Lock-step: wall seconds a round may take before the run counts as stuck (a round is
#: ≈ 110 s sim; lock-step runs ≈ 10-30× on an idle-to-busy 2-core machine).
LOCK_STEP_WALL_PER_ROUND_S = 120.0
#: In lock-step belief_node holds a sighting's belief until the switcher has processed the
#: sighting and re-publishes where sim_node marks it due; the switcher handles its inputs in
#: the simulator's order and re-sends its goal on change only (sim_node takes goals from its
#: acknowledgements, so a wall-clock re-send would change nothing but the log).  Both take
#: simulated time from the inputs' stamps: they need no /clock (one wake-up less per step).
LOCK_STEP_BELIEF = {'lock_step': True, 'use_sim_time': False}
LOCK_STEP_SWITCHER = {'goal_period': 0.0, 'lock_step': True, 'use_sim_time': False}
#: The lock-stepped processes' environment: no default QoS-event handlers (nodes.qos).
LOCK_STEP_ENV = {QOS_EVENTS_ENV: '0'}
#: The lock-stepped nodes spun on rclpy's EventsExecutor (nodes.spin: the
#: SingleThreadedExecutor rebuilds its wait set for every callback, most of a node's CPU);
#: not the recorder: it logs each message's info, which that executor cannot pass.
EVENTS_EXECUTOR_NODES = ('sim_node', 'belief_node', 'switcher_node')
#: History depth of the lock-step's streams (publisher and subscriptions): far more than
#: the readings sim_node may send ahead of the switcher (lock_step.WINDOW_S at 20 Hz).
LOCK_STEP_DEPTH = 1000
#: Lock-step: no reading may be lost, so the switcher's sensor subscriptions (best effort
#: for robots) are RELIABLE with a deep history, and so are sim_node's publishers and the
#: recorder's subscriptions of them (the qos_overrides parameters of every node).
LOCK_STEP_QOS = {
    'sim_node': {f'qos_overrides.{t.absolute}.publisher.depth': LOCK_STEP_DEPTH
                 for t in (wire.AMCL_POSE, wire.ODOM, wire.BATTERY_STATE)},
    # latched: a recorder that subscribes after belief_node's first beliefs still gets them
    'belief_node': {f'qos_overrides.{t.absolute}.publisher.depth': LOCK_STEP_DEPTH
                    for t in (wire.BELIEF, wire.BELIEF_FORECAST)},
    'switcher_node': {
        **{f'qos_overrides./{t.name}.subscription.{policy}': value
           for t in (wire.AMCL_POSE, wire.ODOM, wire.BATTERY_STATE, wire.BELIEF)
           for policy, value in (('reliability', 'reliable'), ('depth', LOCK_STEP_DEPTH))}},
    'recorder_node': {f'qos_overrides.{topic}.subscription.depth': LOCK_STEP_DEPTH
                      for topic in (wire.AMCL_POSE.absolute, wire.ODOM.absolute,
                                    wire.BATTERY_STATE.absolute,
                                    wire.DECISION.absolute, wire.BELIEF.absolute,
                                    wire.HUMAN_OBSERVATION.absolute,
                                    wire.NAVIGATION_STATUS.absolute,
                                    wire.STRATEGY_LIBRARY.absolute,
                                    wire.BELIEF_FORECAST.absolute)},
}
#: The runtime strategy library in the loop (switcher_node's ``library`` parameters): under
#: lock-step deterministic (an adoption at the first legal switching point after its
#: request, whatever the load), free-running adopted when ready.
LIBRARY_SWITCHER = {'library': True}
LIBRARY_MODE = {True: 'deterministic', False: 'free'}      # by lock-step
#: Recorded topics (wire.RECORDED_TOPICS) the demo leaves out: /scan (1.4 kB at 5 Hz,
#: ~20 MB per 30 rounds), TF (tf2_msgs is not pip-installable), the belief posterior,
#: cmd_vel (nothing drives the demo's robot but its navigator), /odom (the switcher,
#: replay and calibration read /amcl_pose) and /clock (the log's times are simulated time
#: already): each stream at 20 Hz is a fifth of the recorder's work.
NOT_RECORDED = (wire.SCAN, wire.TF, wire.TF_STATIC, wire.BELIEF_POSTERIOR, wire.CMD_VEL,
                wire.ODOM, wire.CLOCK)
#: Topics the recorder logs in the demo.
TOPICS = [t for t in wire.RECORDED_TOPICS if t not in {n.absolute for n in NOT_RECORDED}]
#: sim_node holds simulated time at 0 until these subscriptions exist: every input of the
#: switcher has the switcher and the recorder on it, and the recorder has /decision, so the
#: log holds the whole run from its first message (replay needs every input).
WAIT_FOR_SUBSCRIBERS = ','.join(f'{topic.absolute}:{count}' for topic, count in (
    (wire.AMCL_POSE, 2), (wire.BATTERY_STATE, 2), (wire.HUMAN_OBSERVATION, 3), (wire.BELIEF, 2),
    (wire.GOAL_POSE, 2), (wire.DECISION, 1), (wire.ACTIVE_STRATEGY, 1)))
#: Wall seconds to wait for a process to be ready / to exit after SIGINT (switcher_node
#: loads and re-checks its bundle: ~10 s idle, over a minute on a loaded 2-core machine).
READY_TIMEOUT_S = 180.0
EXIT_TIMEOUT_S = 15.0
DRAIN_S = 1.0
#: Largest ROS_DOMAIN_ID (ROS 2's documented range; Fast DDS ports allow up to 232).
MAX_DOMAIN_ID = 232


def _seen(cdr: bytes) -> bool:
    """Whether a CDR std_msgs/String observation (little-endian) says "seen"."""
    if len(cdr) < 8:
        return False
    n = struct.unpack_from('<I', cdr, 4)[0]
    try:
        return wire.parse_observation(cdr[8:8 + n].rstrip(b'\0').decode('utf-8'))[1]
    except (UnicodeDecodeError, wire.WireError):
        return False


def domain_id() -> int:
    """The user's ``ROS_DOMAIN_ID`` if set, else one for this process (1..100)."""
    text = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return 1 + os.getpid() % 100
    if not text.isdigit() or int(text) > MAX_DOMAIN_ID:
        raise UsageError(f'ROS_DOMAIN_ID={text!r} must be an integer in 0..{MAX_DOMAIN_ID}')
    return int(text)


def loop_env() -> dict:
    """The environment of the loop's processes: localhost discovery, :func:`domain_id`."""
    return {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'ROS_DOMAIN_ID': str(domain_id()), 'PYTHONUNBUFFERED': '1'}


def node_command(node: str, params_file: str | None, params: dict) -> list[str]:
    cmd = [sys.executable, '-m', f'rsr_ros.nodes.{node}', '--ros-args']
    if params_file:
        cmd += ['--params-file', params_file]
    for k, v in params.items():
        cmd += ['-p', f'{k}:={_param(v)}']
    return cmd


def _param(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, (list, tuple)):
        return '[' + ','.join(str(x) for x in v) + ']'
    return str(v)


class LogTail:
    """Count ``seen`` observations in the complete chunks of a growing MCAP."""

    def __init__(self, path: str):
        self.path, self.offset, self.channels = path, 8, {}
        self.seen, self.messages, self.topics = 0, 0, set()
        self.sim_time = 0.0         # s: the latest log time (the recorder logs sim time)

    def poll(self) -> None:
        from mcap.records import Channel, Chunk
        from mcap.stream_reader import breakup_chunk

        from rsr_ros.logs.records import parse_record
        if not os.path.exists(self.path):
            return
        with open(self.path, 'rb') as handle:
            handle.seek(self.offset)
            data = handle.read()
        pos = 0
        while pos + 9 <= len(data):
            _, length = struct.unpack('<BQ', data[pos:pos + 9])
            if pos + 9 + length > len(data):
                break
            try:
                record = parse_record(data[pos:pos + 9 + length])
                items = breakup_chunk(record) if isinstance(record, Chunk) else [record]
            except Exception:  # noqa: BLE001 - incomplete tail: read again next time
                break
            for item in items:
                if isinstance(item, Channel):
                    self.channels[item.id] = item.topic
                elif hasattr(item, 'channel_id') and hasattr(item, 'log_time'):
                    topic = self.channels.get(item.channel_id)
                    self.messages += 1
                    self.topics.add(topic)
                    self.sim_time = max(self.sim_time, item.log_time / 1e9)
                    if topic == wire.HUMAN_OBSERVATION.absolute and _seen(item.data):
                        self.seen += 1
            pos += 9 + length
        self.offset += pos


def game_params(domain, library: bool = False) -> dict:
    """Per-node parameters that make the loop's nodes play ``domain``'s game: its config
    (floor plan, battery, miss model), its bundle, a simulated sensor that misses as often
    as the game assumes and a belief filter with p_detect = 1 − missed_detection; with
    ``library`` the switcher's runtime strategy library (LIBRARY_SWITCHER; ``rsr demo``)."""
    missed = float(domain.sensing.missed)
    return {'sim_node': {'config': domain.config_path, 'missed_detection': missed},
            'belief_node': {'p_detect': 1.0 - missed} if missed else {},
            'switcher_node': {'config': domain.config_path,
                              'bundle': bundles.default_path(domain.name),
                              **(LIBRARY_SWITCHER if library else {})}}


def run(folder: str, rounds: int, seed: int, rtf: float | None = None,
        config_dir: str | None = None, timeout_s: float | None = None,
        progress=None, game: dict | None = None, lock_step_mode: str = 'horizon',
        until: float | None = None) -> dict:
    """Run the loop until ``rounds`` sightings (or ``until`` simulated seconds are logged);
    returns {mcap, wall_time, exit codes, sim_time}.

    ``rtf`` None: lock-step (the default; ``lock_step_mode`` horizon, or step: hold at
    every output); a number: free-running at that real-time factor.  A switcher with the
    strategy library (``game``'s switcher_node ``library``) runs it in LIBRARY_MODE of the
    loop unless ``game`` names a ``library_mode``.
    """
    lock = rtf is None
    cfg = config_dir or default_dir()
    os.makedirs(folder, exist_ok=True)
    mcap = os.path.join(folder, 'run.mcap')
    if os.path.lexists(mcap):
        raise UsageError(f'{mcap} exists: refusing to overwrite a log (use a new --run-id)')
    env = {**loop_env(), **(LOCK_STEP_ENV if lock else {})}
    switcher = dict((game or {}).get('switcher_node', {}))
    library = bool(switcher.get('library'))
    if library:
        game = {**game, 'switcher_node': {'library_mode': LIBRARY_MODE[lock], **switcher}}
    waits = WAIT_FOR_SUBSCRIBERS + (f',{wire.BELIEF_FORECAST.absolute}:2' if library else '')
    specs = [
        ('sim_node', {'seed': seed, 'real_time_factor': 0.0 if lock else float(rtf),
                      'missed_detection': 0.0, 'false_alarm': 0.0, 'lock_step': lock,
                      'lock_step_mode': lock_step_mode,
                      'stop_after_sightings': rounds if until is None else 0,
                      'wait_for_subscribers': waits}),
        ('recorder_node', {'output': mcap, 'use_sim_time': True, 'topics': TOPICS,
                           'flush_period': 0.5}),
        ('belief_node', {'use_sim_time': True, **(LOCK_STEP_BELIEF if lock else {})}),
        ('switcher_node', {'use_sim_time': True, **(LOCK_STEP_SWITCHER if lock else {})}),
    ]
    procs, logs = {}, {}
    wall0 = time.monotonic()
    tail = LogTail(mcap)
    try:
        for node, params in specs:
            yaml_file = os.path.join(cfg, f'{node}.yaml')
            params = {**params, **(LOCK_STEP_QOS[node] if lock and node in LOCK_STEP_QOS
                                   else {}), **(game or {}).get(node, {})}  # game_params
            cmd = node_command(node, yaml_file if os.path.exists(yaml_file) else None, params)
            logs[node] = open(os.path.join(folder, f'{node}.log'), 'w', encoding='utf-8')
            node_env = {**env, EXECUTOR_ENV: 'events'} if lock and \
                node in EVENTS_EXECUTOR_NODES else env
            procs[node] = subprocess.Popen(cmd, env=node_env, stdout=logs[node],
                                           stderr=subprocess.STDOUT)
            if node == 'recorder_node':     # wait until it logs (the sim's latched map)
                _wait(lambda: (tail.poll(), wire.MAP.absolute in tail.topics)[1], procs,
                      'recorder writing /map')
        _wait(lambda: (tail.poll(), wire.GOAL_POSE.absolute in tail.topics)[1], procs,
              'the first /goal_pose')
        limit = timeout_s or READY_TIMEOUT_S + rounds * (
            LOCK_STEP_WALL_PER_ROUND_S if lock else 600.0 / rtf)
        while tail.seen < rounds and (until is None or tail.sim_time < until):
            _alive(procs)
            if time.monotonic() - wall0 > limit:
                raise UsageError(f'loop: only {tail.seen} of {rounds} rounds after '
                                 f'{limit:.0f} s wall (see {folder}/*.log)')
            time.sleep(0.5)
            tail.poll()
            if progress:
                progress(tail.seen, rounds, tail.sim_time)
        codes = _stop(procs)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()
    bad = {n: c for n, c in codes.items() if c != 0}
    if bad:
        raise UsageError(f'loop: processes did not exit cleanly: {bad} (see {folder}/*.log)')
    return {'mcap': mcap, 'wall_time': time.monotonic() - wall0, 'exit_codes': codes,
            'sim_time': tail.sim_time, 'rounds': tail.seen,
            'real_time_factor': rtf, 'lock_step': lock_step_mode if lock else None,
            'domain_id': int(env['ROS_DOMAIN_ID'])}


def _alive(procs) -> None:
    for node, p in procs.items():
        if p.poll() is not None:
            raise UsageError(f'loop: {node} exited with {p.returncode} before the run ended')


def _wait(ready, procs, what: str) -> None:
    t0 = time.monotonic()
    while not ready():
        _alive(procs)
        if time.monotonic() - t0 > READY_TIMEOUT_S:
            raise UsageError(f'loop: timed out after {READY_TIMEOUT_S:.0f} s waiting for {what}')
        time.sleep(0.2)


def _stop(procs) -> dict:
    """SIGINT in data-flow order; the exit code of each process."""
    codes = {}
    for group in (['sim_node'], ['belief_node', 'switcher_node'], ['recorder_node']):
        for node in group:
            procs[node].send_signal(signal.SIGINT)
        for node in group:
            try:
                codes[node] = procs[node].wait(EXIT_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                procs[node].kill()
                codes[node] = procs[node].wait()
        time.sleep(DRAIN_S if group[0] == 'sim_node' else 0.0)
    return codes
