"""A spun node is destroyed on the spinning thread, its context still up, on SIGINT/SIGTERM.

rclpy's own signal handler shuts the context down from another thread while the spinning
one may be inside rcl, and its SIGINT raises KeyboardInterrupt at whatever bytecode the
spinning thread is at; the recorder died of SIGSEGV on a CI run's SIGINT (stop 21).  Every
node's ``main`` is ``nodes.spin.spin_main``; here a probe node records, at its destruction,
whether the context was up, which thread destroyed it and whether a KeyboardInterrupt went
through the spin.
"""
import json
import os
import signal
import subprocess
import sys

from conftest import read_until, stop
import pytest

PROBE = r'''
import json, sys, threading
import rclpy
from rclpy.node import Node
from std_msgs.msg import String
from rsr_ros.nodes import spin

class Probe(Node):
    """Publishes to and hears itself, so the spin is inside rcl (take) when signalled."""
    def __init__(self):
        super().__init__('probe')
        pub = self.create_publisher(String, 'probe', 10)
        self.create_subscription(String, 'probe', lambda msg: None, 10)
        self.create_timer(0.001, lambda: pub.publish(String(data='x' * 1000)))
        self.get_logger().info('probe ready')

    def destroy_node(self):
        seen = {'ok': rclpy.ok(), 'main': threading.current_thread() is threading.main_thread(),
                'interrupted': INTERRUPTED}
        out = super().destroy_node()
        print('destroyed ' + json.dumps(seen), flush=True)
        return out

INTERRUPTED = []

def noting(cls):
    """``cls`` whose spin notes a KeyboardInterrupt raised through it (at any bytecode)."""
    class Noting(cls):
        def spin_once(self, *args, **kwargs):
            try:
                return super().spin_once(*args, **kwargs)
            except KeyboardInterrupt:
                INTERRUPTED.append('spin_once')
                raise

        def spin(self, *args, **kwargs):
            try:
                return super().spin(*args, **kwargs)
            except KeyboardInterrupt:
                INTERRUPTED.append('spin')
                raise
    return Noting

spin.SingleThreadedExecutor = noting(spin.SingleThreadedExecutor)  # the EventsExecutor's
# spin is C++: a KeyboardInterrupt cannot go through it mid-way
sys.exit(spin.spin_main('probe', Probe, sys.argv))
'''


@pytest.mark.parametrize('executor', ['default', 'events'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_signal_destroys_the_node_before_the_context_goes(executor, sig):
    env = {**os.environ, 'PYTHONUNBUFFERED': '1', 'RSR_ROS_EXECUTOR': executor}
    proc = subprocess.Popen(
        [sys.executable, '-c', PROBE],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = read_until(proc, 'probe ready', 120.0)
    code, _, seen = stop(proc, sig, seen)
    assert code == 0, seen
    assert 'Traceback' not in seen, seen
    assert 'destroyed ' in seen, f'the node was not destroyed (whole): {seen}'
    probe = json.loads(seen.split('destroyed ')[1].splitlines()[0])
    assert probe == {'ok': True, 'main': True, 'interrupted': []}, seen
