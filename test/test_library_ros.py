"""The strategy library in ROS (issue 17 item 7): the 4-process loop with the library on,
deterministic under lock-step, adopts strategies that the log carries and replay re-checks
without synthesizing; a worker that fails leaves switcher_node playing θ/τ with a WARN."""
import json
import time

from conftest import RosHarness
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
import rclpy
from sensor_msgs.msg import BatteryState
from std_msgs.msg import Float64MultiArray, String
from test_switcher_node import odom

from rsr_ros.apps.plots import report
from rsr_ros.core.library import short_id
from rsr_ros.errors import ConfigError
from rsr_ros.logs import replay, replay_library
from rsr_ros.logs.runlog import read_run
from rsr_ros.nodes.belief_node import to_msg
from rsr_ros.nodes.qos import OBSERVATION_QOS, STATE_QOS, STREAM_QOS
from rsr_ros.nodes.switcher_parameters import check_parameters, PARAMETERS
from rsr_ros.runtime import wire
from rsr_ros.runtime.worker import ReplaySource

#: The loop's rounds: conftest's demo_loop (`rsr demo --only loop`, the robust game with the
#: library, one round on DEMO_LOOP_SEED) runs 16 s of simulated time; the robust game's first
#: legal switching point comes ~15 s in, with the uniform start belief in no S_i (a request)
#: and the start's forecast requested too: both adopted there.
ROUNDS = 1
#: A belief the test bundle's candidates serve badly (certified gap > 0.5): ρ_p is wanted.
FAR = [0.45, 0.45, 0.1]
LABELS = ['R1', 'R4', 'R8']
WAIT_S = 30.0


def test_ros_loop_adopts_logged_strategies_and_replays_them_exactly(demo_loop):
    """The demo's ROS loop (launcher.game_params of the robust game, library on), shared with
    test_replay_provenance: the processes exit 0 (the demo's summary.json keeps the
    launcher's exit codes), the adoptions are in the log and replay re-checks them."""
    code, folder = demo_loop
    with open(folder / 'summary.json', encoding='utf-8') as f:
        loop = json.load(f)['loop']
    assert code == 0 and loop['mode'] == 'ros' and loop['rounds'] == ROUNDS
    assert set(loop['exit_codes']) == {'sim_node', 'recorder_node', 'belief_node',
                                       'switcher_node'}
    assert set(loop['exit_codes'].values()) == {0}
    info = {'mcap': str(folder / 'run.mcap')}
    run, _ = read_run(info['mcap'])
    assert run.forecasts, 'belief_node forecast not recorded'
    messages = [m for _, m in replay_library.messages(run)]
    adopted = [m for m in messages if m['event'] == 'adopted']
    assert adopted, [m['event'] for m in messages]
    records = [json.loads(text) for _, text in run.decisions]
    assert records[0]['library']['settings']['mode'] == 'deterministic'
    named = {i for r in records if r.get('library') for i in r['library']['adopted']}
    assert {short_id(m['id']) for m in adopted} <= named
    assert any(r['consumed'].get('forecast') for r in records)    # fed where it was consumed
    res = replay.replay(info['mcap'])
    assert res.ok, str(res.divergence)
    assert isinstance(res.runtime.library.source, ReplaySource)   # re-checked, not synthesized
    assert res.runtime.library.added == len(adopted)
    summary = report.analyse(info['mcap'], optimum=False)
    assert summary['replay']['ok'], summary['replay']['divergence']


def battery(fraction):
    msg = BatteryState()
    msg.percentage = float(fraction)
    return msg


def test_a_failing_worker_leaves_the_switcher_playing_with_a_warn(files):
    """Every synthesis runs past a 1 ms time limit: the request fails, /diagnostics says
    WARN with the reason, and the switcher goes on stepping its offline strategies."""
    ros = RosHarness(WAIT_S, files)
    try:
        node = ros.switcher(pose_source='map', library=True, library_mode='free',
                            library_time_limit=1e-3, battery_timeout=600.0)
        probe = ros.add(rclpy.create_node('library_probe', context=ros.context))
        diagnostics = []
        probe.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 50)
        pubs = {'belief': probe.create_publisher(Float64MultiArray, 'belief', STATE_QOS),
                'odom': probe.create_publisher(type(odom(0, 0)), 'odom', STREAM_QOS),
                'battery': probe.create_publisher(BatteryState, 'battery_state', STREAM_QOS),
                'obs': probe.create_publisher(String, 'human_observation', OBSERVATION_QOS)}
        ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()),
                       'discovery')
        rt, lib = node.runtime, node.runtime.library
        pubs['odom'].publish(odom(*rt.fp.positions[rt.domain.dock]))    # docked, full
        ros.spin_until(lambda: rt.pose is not None, 'pose')
        pubs['belief'].publish(to_msg(LABELS, FAR))
        pubs['battery'].publish(battery(1.0))
        ros.spin_until(lambda: rt.p is not None and rt.battery is not None, 'belief, battery')
        deadline = time.monotonic() + WAIT_S   # the worker process starts meanwhile
        while lib.last_failure is None:
            assert time.monotonic() < deadline, f'no failure within {WAIT_S} s: {lib.stats()}'
            need, steps = rt.need, rt.steps
            kind, arg = need
            if kind == 'arrival':
                pubs['odom'].publish(odom(*rt.fp.positions[arg]))
            elif kind == 'observation':
                pubs['obs'].publish(String(data=f'{arg}:{"seen" if arg == "R8" else "not_seen"}'))
            elif kind == 'battery':
                pubs['battery'].publish(battery(1.0))
            else:
                pytest.fail(f'switcher stuck: {rt.waiting}')
            ros.spin_until(lambda: rt.steps > steps or rt.need != need or
                           lib.last_failure is not None, f'a step after {need}')
        assert lib.last_failure is not None and 'timeout' in lib.last_failure
        assert not rt.holding and lib.added == 0

        def warned():
            for msg in diagnostics:
                for s in msg.status:
                    if s.name.endswith('strategy library') and s.level == DiagnosticStatus.WARN:
                        return s.message
            return None
        ros.spin_until(warned, 'a WARN strategy library diagnostic')
        assert 'timeout' in warned()
        steps = rt.steps                    # and it plays on with the offline strategies
        kind, arg = rt.need
        assert kind in ('arrival', 'observation', 'battery'), rt.waiting
        if kind == 'arrival':
            pubs['odom'].publish(odom(*rt.fp.positions[arg]))
        elif kind == 'observation':
            pubs['obs'].publish(String(data=f'{arg}:not_seen'))
        else:
            pubs['battery'].publish(battery(1.0))
        ros.spin_until(lambda: rt.steps > steps, 'a step after the failure')
    finally:
        ros.close()


def test_library_parameters_are_validated():
    values = {name: default for name, (default, _) in PARAMETERS.items()}
    check_parameters({**values, 'library': True})           # free, without lock-step: fine
    for bad, why in (({'library_mode': 'eager'}, 'library_mode'),
                     ({'library': True, 'library_mode': 'deterministic'}, 'lock_step'),
                     ({'library_gap_threshold': -0.1}, 'library_gap_threshold'),
                     ({'library_cap': 0}, 'library_cap'),
                     ({'library_time_limit': 0.0}, 'library_time_limit')):
        with pytest.raises(ConfigError, match=why):
            check_parameters({**values, **bad})
    assert {wire.STRATEGY_LIBRARY, wire.BELIEF_FORECAST} <= set(wire.TOPICS)    # recorded
