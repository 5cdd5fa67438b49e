"""switcher_node in-process (own rclpy.Context): topics equal to the core runtime, bad input."""
import json
import os
import subprocess
import sys
import time

from conftest import assert_stops, RosHarness
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import BatteryState
from std_msgs.msg import Float64MultiArray, Int32, String

from rsr_ros.bundle import format as bundles
from rsr_ros.domains.service_robot import ServiceRobot
from rsr_ros.nodes.belief_node import to_msg
from rsr_ros.nodes.qos import EVENT_QOS, OBSERVATION_QOS, STATE_QOS, STREAM_QOS
from rsr_ros.runtime.mission import MissionRuntime

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS_FILE = os.path.join(REPO, 'config', 'switcher_node.yaml')
#: Seconds to wait for discovery or for a message (discovery can take seconds).
WAIT_S = 15.0


class Ros(RosHarness):
    """One private context: the node under test, a probe publishing inputs, recording outputs."""

    def __init__(self, files):
        super().__init__(WAIT_S, files)

    def switcher(self, **params):
        return super().switcher(**{'pose_source': 'map', **params})  # map-frame Odometry

    def probe(self):
        node = self.add(rclpy.create_node('switcher_probe', context=self.context))
        self.got = {k: [] for k in ('goal', 'goal_room', 'active_strategy', 'bounds',
                                    'switch_event', 'decision')}
        types = {'goal': PoseStamped, 'goal_room': String, 'active_strategy': Int32,
                 'bounds': Float64MultiArray, 'switch_event': String, 'decision': String}
        for topic, kind in types.items():
            qos = EVENT_QOS if topic in ('switch_event', 'decision') else STATE_QOS
            name = 'goal_pose' if topic == 'goal' else topic
            node.create_subscription(kind, name, lambda m, t=topic: self.got[t].append(m), qos)
        self.pubs = {'belief': node.create_publisher(Float64MultiArray, 'belief', STATE_QOS),
                     'odom': node.create_publisher(Odometry, 'odom', STREAM_QOS),
                     'battery': node.create_publisher(BatteryState, 'battery_state',
                                                      STREAM_QOS),
                     'obs': node.create_publisher(String, 'human_observation',
                                                  OBSERVATION_QOS)}
        self.spin_until(lambda: all(p.get_subscription_count() > 0
                                    for p in self.pubs.values()), 'discovery')
        return node


@pytest.fixture
def ros(files):
    r = Ros(files)
    yield r
    r.close()


def odom(x, y, frame='map'):
    msg = Odometry()
    msg.header.frame_id = frame
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
    return msg


def battery(fraction):
    msg = BatteryState()
    msg.percentage = float(fraction)
    return msg


def test_late_joiner_gets_goal_strategy_and_empty_bounds(ros):
    node = ros.switcher()
    ros.probe()                                   # created after the node: TRANSIENT_LOCAL
    ros.spin_until(lambda: ros.got['goal'] and ros.got['active_strategy']
                   and ros.got['bounds'] and ros.got['goal_room'], 'latched state')
    goal = ros.got['goal'][-1]
    assert goal.header.frame_id == 'map'
    assert (goal.pose.position.x, goal.pose.position.y) == (node.runtime.goal.x,
                                                            node.runtime.goal.y)
    assert ros.got['goal_room'][-1].data == 'R1'          # no belief: strategy 1 → R1
    assert ros.got['active_strategy'][-1].data == 1
    assert list(ros.got['bounds'][-1].data) == []


def test_belief_odom_battery_observation_drive_the_same_decisions(ros, files):
    node = ros.switcher()
    ros.probe()
    b, domain = bundles.load(files[1]), ServiceRobot.from_config(files[0])
    local = MissionRuntime(b, domain, belief_timeout=0.0)
    p2 = [float(v) for v in b.P[1]]
    ros.pubs['belief'].publish(to_msg(['R1', 'R4', 'R8'], p2))
    expected = list(local.on_belief(p2).decisions)             # the start choice: ρ2
    ros.spin_until(lambda: ros.got['active_strategy']
                   and ros.got['active_strategy'][-1].data == 2, 'strategy 2')
    ros.spin_until(lambda: ros.got['goal_room'] and ros.got['goal_room'][-1].data == 'R4',
                   'goal R4')
    ros.spin_until(lambda: ros.got['bounds'] and len(ros.got['bounds'][-1].data) == 2,
                   'bounds')
    np.testing.assert_allclose(ros.got['bounds'][-1].data, local.bounds(), rtol=0, atol=1e-9)
    ros.pubs['battery'].publish(battery(1.0))
    local.on_battery(100.0)
    for _ in range(2):                       # dock → … → R4_look in one arrival, the reveal
        kind, arg = local.need
        if kind == 'arrival':
            x, y = local.fp.positions[arg]
            ros.pubs['odom'].publish(odom(x, y))
            expected += local.on_pose(x, y).decisions
        else:
            assert kind == 'observation'
            ros.pubs['obs'].publish(String(data=f'{arg}:seen'))
            expected += local.on_observation(arg, True).decisions
        ros.spin_until(lambda: len(ros.got['decision']) >= len(expected), 'decision')
    got = [json.loads(m.data) for m in ros.got['decision']]
    keys = ('g', 'e', 'a', 'g_next', 'active', 'switched', 'reason')
    assert [{k: d[k] for k in keys} for d in got] == \
        [{k: d.as_dict()[k] for k in keys} for d in expected]
    assert any(d['output_name'] == 'stay' and d['input_name'] == 'here' for d in got)
    ros.spin_until(lambda: ros.got['goal_room'][-1].data == 'dock', 'goal dock')
    assert node.runtime.g == local.g


def test_bad_inputs_are_ignored_with_the_last_valid_belief_kept(ros):
    node = ros.switcher()
    ros.probe()
    ros.pubs['belief'].publish(to_msg(['R1', 'R4', 'R8'], [0.6, 0.3, 0.1]))
    ros.spin_until(lambda: node.runtime.p is not None, 'belief')
    ros.spin_until(lambda: ros.got['decision'], 'the start record of the belief')
    bad = [to_msg(['R1', 'R4', 'R8'], [float('nan'), 0.5, 0.5]),
           to_msg(['R1', 'R4', 'R8'], [0.5, 0.6, -0.1]),
           to_msg(['R1', 'R4', 'R9'], [0.2, 0.3, 0.5]),
           to_msg(['R1', 'R4'], [0.5, 0.5]),
           Float64MultiArray(data=[0.2, 0.3, 0.5])]            # no layout at all
    for k, msg in enumerate(bad, 1):     # one at a time: the latched topic keeps only one
        ros.pubs['belief'].publish(msg)
        ros.spin_until(lambda: node.rejected['belief'] == k, f'bad belief {k} rejected')
    ros.pubs['odom'].publish(odom(-3.0, 1.0))                  # outside the floor plan
    ros.pubs['odom'].publish(odom(7.0, 3.0, frame='odom'))     # wrong frame
    ros.pubs['battery'].publish(battery(float('nan')))
    ros.pubs['obs'].publish(String(data='R9:seen'))
    ros.pubs['obs'].publish(String(data='gibberish'))
    want = {'belief': len(bad), 'odom': 2, 'battery': 1, 'observation': 2}
    # every bad message arrived and was rejected (none was taken as valid input)
    ros.spin_until(lambda: node.rejected == want, f'rejections {want}')
    np.testing.assert_allclose(node.runtime.p, [0.6, 0.3, 0.1])
    assert node.runtime.pose is None and node.runtime.battery is None
    assert node.runtime._pending == {} and node.runtime.steps == 0
    # only the start choice of the valid belief
    assert [json.loads(m.data)['kind'] for m in ros.got['decision']] == ['start']


def test_parameters_are_validated_with_a_reason(ros):
    node = ros.switcher()
    bad = node.set_parameters([Parameter('belief_timeout', value=-1.0)])[0]
    assert not bad.successful and 'belief_timeout' in bad.reason
    bad = node.set_parameters([Parameter('arrival_tolerance', value=0.0)])[0]
    assert not bad.successful and 'arrival_tolerance' in bad.reason
    bad = node.set_parameters([Parameter('frame_id', value=' ')])[0]
    assert not bad.successful and 'frame_id' in bad.reason
    ro = node.set_parameters([Parameter('bundle', value='/elsewhere.json')])[0]
    assert not ro.successful
    ok = node.set_parameters([Parameter('arrival_tolerance', value=0.4),
                              Parameter('belief_timeout', value=3.0)])[0]
    assert ok.successful
    assert node.runtime.arrival_tolerance == 0.4 and node.runtime.belief_timeout == 3.0


def run_node(*ros_args, timeout=30):
    return subprocess.run([sys.executable, '-m', 'rsr_ros.nodes.switcher_node', '--ros-args',
                           *ros_args], capture_output=True, text=True, timeout=timeout)


def test_bad_bundle_exits_with_one_line(files, tmp_path):
    config, path = files
    broken = tmp_path / 'broken.json'
    broken.write_text('{"schema_version": 1')
    data = json.loads(open(path, encoding='utf-8').read())
    data['game']['fingerprint'] = '0' * 64
    other = tmp_path / 'other.json'
    other.write_text(json.dumps(data))
    for bundle, words in ((tmp_path / 'missing.json', 'no such bundle'),
                          (broken, 'not valid JSON'), (other, 'fingerprint')):
        proc = run_node('-p', f'bundle:={bundle}', '-p', f'config:={config}')
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and words in lines[0] and 'Traceback' not in proc.stderr
        assert lines[0].startswith('switcher_node: error:')


def test_params_file_and_sigint(files):
    config, path = files
    proc = subprocess.Popen(
        [sys.executable, '-m', 'rsr_ros.nodes.switcher_node', '--ros-args', '--params-file',
         PARAMS_FILE, '-p', f'bundle:={path}', '-p', f'config:={config}'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + WAIT_S
        lines = []
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            lines.append(line)
            if 'switcher_node ready' in line or not line:
                break
        assert any('no belief yet' in x for x in lines), ''.join(lines)
        assert_stops(proc, what='switcher_node', seen=''.join(lines))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
