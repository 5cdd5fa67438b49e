"""Benchmark: the four-process ROS loop on the launcher's default game (the paper's service
robot, perfect sensing), lock-stepped, and what its log holds.

``run(quick)``: ``launcher.run`` with no game parameters, seed SEED, ROUNDS rounds (quick:
QUICK_ROUNDS), then the checks the test suite ran on it until 2026-12-24 (its scenario moved
here; the suite asserts the same on the robust game's horizon run, test_closed_loop
``test_ros_multi_process_loop``): every process exited 0, the MCAP decodes with rosbags and
with mcap_ros2 (the same message count), ``report.analyse`` replays every decision, the
report counts the rounds run and no violation.  Recorded: wall and simulated time, the
counts and each check's outcome.
"""
from __future__ import annotations

import json
from pathlib import Path
import sys
import tempfile

#: Rounds of the full benchmark and of ``--quick``; the seed (the suite's old one).
ROUNDS, QUICK_ROUNDS, SEED = 5, 2, 4
#: Wall seconds the loop may take, per round beyond the start (lock-step, busy machine).
TIMEOUT_S = 240.0


def decoded_counts(path: str) -> tuple[int, int]:
    """Messages of ``path`` that rosbags (Jazzy type store) and mcap_ros2 each decode."""
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        n = sum(1 for c, _, raw in r.messages() if r.deserialize(raw, c.msgtype) is not None)
    return n, sum(1 for m in read_ros2_messages(path) if m.ros_msg is not None)


def run(quick: bool = False) -> dict:
    from rsr_ros.apps.loop import launcher
    from rsr_ros.apps.plots import report
    rounds = QUICK_ROUNDS if quick else ROUNDS
    with tempfile.TemporaryDirectory() as tmp:
        info = launcher.run(tmp, rounds=rounds, seed=SEED, timeout_s=TIMEOUT_S * rounds)
        rosbags_n, mcap_ros2_n = decoded_counts(info['mcap'])
        summary = report.analyse(info['mcap'], optimum=False)
    checks = {'exit_codes_0': set(info['exit_codes'].values()) == {0},
              'decoded_by_both_readers': rosbags_n == mcap_ros2_n > 100,
              'replay_ok': bool(summary['replay']['ok']),
              'rounds_counted': summary['rounds'] == rounds,
              'no_violation': summary['violations']['total'] == 0}
    return {'rounds': rounds, 'seed': SEED, 'wall_s': round(info['wall_time'], 1),
            'sim_s': round(info['sim_time'], 1), 'exit_codes': info['exit_codes'],
            'messages': {'rosbags': rosbags_n, 'mcap_ros2': mcap_ros2_n},
            'replay_checked': summary['replay'].get('checked'),
            'violations': summary['violations']['total'], 'checks': checks,
            'all_checks_pass': all(checks.values())}


if __name__ == '__main__':
    print(json.dumps(run('--quick' in sys.argv), indent=1))
