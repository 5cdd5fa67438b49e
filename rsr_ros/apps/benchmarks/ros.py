"""Benchmark of the ROS path: belief + game input → goal_pose across processes, step time.

This process publishes ``belief`` and the input that completes a step (odom at the next
waypoint, a battery reading, an observation) and measures until the switcher_node in a
second process answers with ``decision`` and, when the room goal changes, with ``goal_pose``
(loopback, localhost discovery, the default RMW).  A core runtime fed the same inputs
says what to send next and which inputs change the goal.  Target: goal p99 < 5 ms.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

from rsr_ros.apps.loop.launcher import domain_id

#: The belief → goal latency the switcher must stay below at the 99th percentile (ms).
TARGET_P99_MS = 5.0
#: Seconds to wait for discovery, node start-up or one answer.
WAIT_S = 30.0
#: Seconds a changed belief is given to reach the switcher before the next input.
BELIEF_SETTLE_S = 0.05
#: Where the scripted human is, round by round (cycled).
HUMANS = ('R8', 'R4', 'R1')


def _bundle(domain, folder: str) -> str:
    """The installed/source bundle if current, else one synthesized into ``folder``."""
    from rsr_ros.bundle import format as bundles
    from rsr_ros.domains.synthesis import is_stale
    path = bundles.default_path(domain.name)
    if is_stale(domain, path) is None:
        return path
    path = os.path.join(folder, 'bundle.json')
    bundles.save(path, domain.build_bundle())
    return path


def _stats(values_ms) -> dict:
    v = np.asarray(values_ms, dtype=float)
    return {'n': int(v.size), 'median_ms': float(np.median(v)),
            'p99_ms': float(np.quantile(v, 0.99)), 'max_ms': float(v.max())}


def _step_times(bundle, domain, n: int) -> dict:
    """Wall time of the runtime input call that completes a step (no ROS), µs."""
    from rsr_ros.runtime.mission import MissionRuntime
    rt = MissionRuntime(bundle, domain, belief_timeout=0.0)
    rt.on_belief(bundle.P[0], 0.0)
    rt.on_battery(100.0)
    times, k = [], 0
    clock = time.perf_counter_ns
    while len(times) < n:
        kind, arg = rt.need
        human = HUMANS[k % len(HUMANS)]
        t0 = clock()
        if kind == 'arrival':
            update = rt.on_pose(*rt.fp.positions[arg])
        elif kind == 'battery':
            update = rt.on_battery(arg * domain.battery.resolution)
        else:
            update = rt.on_observation(arg, arg == human)
            k += arg == human
        dt = (clock() - t0) / 1e3
        times.append(dt / max(1, len(update.decisions)))
    v = np.asarray(times)
    return {'n': int(v.size), 'median_us': float(np.median(v)),
            'p99_us': float(np.quantile(v, 0.99))}


def run(quick: bool = False) -> dict:
    """Median/p99 of belief→decision and belief→goal across two processes; step time."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(domain_id())    # the user's, else 1..100 by pid
    from rsr_ros.bundle import format as bundles
    from rsr_ros.domains.service_robot import ServiceRobot
    from rsr_ros.nodes.probe import SwitcherProbe   # rclpy: imported only when run
    from rsr_ros.runtime.mission import MissionRuntime

    goal_samples = 20 if quick else 200
    domain = ServiceRobot.from_config()
    with tempfile.TemporaryDirectory() as folder:
        path = _bundle(domain, folder)
        bundle = bundles.load(path)
        proc = subprocess.Popen(
            [sys.executable, '-m', 'rsr_ros.nodes.switcher_node', '--ros-args', '-p',
             f'bundle:={path}', '-p', 'belief_timeout:=0.0', '--log-level', 'warn'],
            env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        probe = SwitcherProbe('ros_bench_probe')
        arrived, clock = probe.arrived, probe.clock

        def wait(condition, what):
            probe.spin_until(condition, f'ros benchmark: {what}', WAIT_S,
                             alive=lambda: proc.poll() is None)

        try:
            wait(lambda: probe.matched() and arrived['goal'], 'discovery')
            local = MissionRuntime(bundle, domain, belief_timeout=0.0)
            labels = list(local.labels)
            goal_ms, decision_ms, goal_cb_ms, goal_sent_ms = [], [], [], []
            core = []       # the core's decisions, to check the switcher's against
            k, P = 0, bundle.P
            round_p = P[0]
            local.on_battery(100.0)
            probe.battery(1.0)
            last_goal = local.goal
            while len(goal_ms) < goal_samples:
                kind, arg = local.need
                n_goal, n_dec = len(arrived['goal']), len(arrived['decision'])
                t0 = clock()
                probe.belief(labels, round_p)
                u0 = local.on_belief(round_p, labels=labels)
                if kind == 'arrival':
                    x, y = (float(v) for v in local.fp.positions[arg])
                    probe.pose(x, y)
                    update = local.on_pose(x, y)
                elif kind == 'battery':
                    fraction = (arg + 0.5) * domain.battery.resolution / 100
                    probe.battery(fraction)
                    update = local.on_battery(100.0 * float(np.float32(fraction)))
                else:
                    seen = arg == HUMANS[k % len(HUMANS)]
                    probe.observation(arg, seen)
                    update = local.on_observation(arg, seen)
                    k += seen
                decisions = u0.decisions + update.decisions
                core += decisions
                if decisions:
                    wait(lambda: len(arrived['decision']) >= n_dec + len(decisions),
                         f'{len(decisions)} decisions after {kind} {arg}')
                    decision_ms.append(1e-6 * (arrived['decision'][n_dec][1] - t0))
                if local.goal != last_goal:      # the switcher publishes a new goal_pose
                    last_goal = local.goal
                    wait(lambda: len(arrived['goal']) > n_goal, 'goal')
                    cb, received, sent, _ = arrived['goal'][n_goal]
                    goal_ms.append(1e-6 * (received - t0))
                    goal_cb_ms.append(1e-6 * (cb - t0))
                    goal_sent_ms.append(1e-6 * (sent - t0))
                if round_p is not P[k % len(P)]:
                    # a new round: another candidate p (switches happen).  Sent on its own
                    # and given time to arrive, so no input overtakes it on another topic.
                    round_p = P[k % len(P)]
                    probe.belief(labels, round_p)
                    local.on_belief(round_p, labels=labels)
                    probe.spin_for(BELIEF_SETTLE_S)
        finally:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            probe.close()
        published = probe.decisions()
        if [(d['g'], d['g_next'], d['active']) for d in published] != \
                [(d.g, d.g_next, d.active) for d in core]:
            raise RuntimeError('ros benchmark: the switcher_node decisions differ from the core')
        goal, decision = _stats(goal_ms), _stats(decision_ms)
        goal_cb, goal_sent = _stats(goal_cb_ms), _stats(goal_sent_ms)
        rmw = os.environ.get('RMW_IMPLEMENTATION', 'default (rmw_fastrtps_cpp)')
        return {
            'setup': f'2 processes, loopback, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, {rmw}; '
                     'from publishing /belief (+ the input completing a step) to the rmw '
                     'receive time of the answer in this process',
            'belief_to_goal': goal,
            'belief_to_decision': decision,
            'belief_to_goal_published': goal_sent,
            'belief_to_goal_callback': goal_cb,
            'target_p99_ms': TARGET_P99_MS,
            'meets_target': goal['p99_ms'] < TARGET_P99_MS,
            'runtime_step': _step_times(bundle, domain, 2_000 if quick else 20_000),
            'decisions_checked': len(core),
        }
