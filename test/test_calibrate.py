"""rsr calibrate: the fitted rates of a synthetic log with known physics, errors, reserve."""
import json
import math

import numpy as np
import pytest

from rsr_ros import domains
from rsr_ros.apps.cli import main
from rsr_ros.apps.loop.record import encoder
from rsr_ros.logs.calibrate import calibrate
from rsr_ros.logs.writer import McapWriter, qos_profile

#: The physics the synthetic robot follows (different from the config's on purpose).
K_D, K_T, K_C = 6.0, 0.05, 3.0
SPEED, DT = 0.2, 0.05


def drive(fp, names):
    """Poses and battery of a robot driving the waypoint path ``names`` then charging."""
    t, b, rows = 0.0, 100.0, []
    nodes = [fp.node(n) for n in names]
    for a, c in zip(nodes, nodes[1:]):
        pa, pc = fp.positions[a], fp.positions[c]
        steps = max(1, int(math.ceil(np.linalg.norm(pc - pa) / (SPEED * DT))))
        for k in range(1, steps + 1):
            prev = pa + (pc - pa) * (k - 1) / steps
            p = pa + (pc - pa) * k / steps
            t += DT
            b -= K_D * float(np.linalg.norm(p - prev)) + K_T * DT
            rows.append((t, p, b))
        if fp.node_names[c].endswith('_look'):      # a look: stopped, off the dock
            for _ in range(100):
                t += DT
                b -= K_T * DT
                rows.append((t, p, b))
    for _ in range(200):                          # on the dock: charge
        t += DT
        b = min(100.0, b + K_C * DT)
        rows.append((t, rows[-1][1], b))
    return rows


@pytest.fixture(scope='module')
def log(tmp_path_factory):
    domain = domains.get('service_robot')
    fp = domain.floorplan
    path = fp.path(fp.node('dock'), fp.node('R1_look'))      # dock → R1 → dock, then charge
    names = [fp.node_names[k] for k in path + path[::-1][1:]]
    rows = drive(fp, names)
    out = tmp_path_factory.mktemp('cal') / 'run.mcap'
    odom_t, bat_t = 'nav_msgs/msg/Odometry', 'sensor_msgs/msg/BatteryState'
    with McapWriter(str(out)) as w:
        w.add_topic('/odom', odom_t, [qos_profile(depth=10)])
        w.add_topic('/battery', bat_t, [qos_profile(depth=10)])
        for t, p, b in rows:
            ns = int(round(t * 1e9))
            stamp = {'sec': ns // 10**9, 'nanosec': ns % 10**9}
            w.write('/odom', encoder(odom_t)({'header': {'stamp': stamp, 'frame_id': 'map'},
                                              'pose': {'pose': {'position': {
                                                  'x': float(p[0]), 'y': float(p[1])}}}}), ns)
            w.write('/battery', encoder(bat_t)({'header': {'stamp': stamp},
                                                'percentage': b / 100.0}), ns)
    return str(out), domain


def test_fit_recovers_the_physics(log):
    path, domain = log
    cal = calibrate(path, domain)
    assert cal.drain_per_metre == pytest.approx(K_D, rel=1e-3)
    assert cal.drain_per_second == pytest.approx(K_T, rel=2e-2)
    assert cal.charge_per_second == pytest.approx(K_C, rel=1e-3)
    assert cal.model_error.worst < 0.05                 # float32 readings only
    assert cal.model_error.n >= 4


def test_reserve_covers_the_worst_trip_shortfall(log):
    path, domain = log
    cal = calibrate(path, domain)
    res = domain.battery.resolution
    assert cal.recommended_reserve >= cal.worst_trip_shortfall + res - 1e-9
    # a game whose drain is the config's 7 %/m over-charges 6 %/m physics: margins ≥ 0
    assert cal.game_margin.median > 0


def test_cli_json_and_bad_input(log, tmp_path, capsys):
    path, _ = log
    assert main(['calibrate', path, '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {'drain_per_metre', 'model_error', 'recommended_reserve'}
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not an mcap file at all')
    assert main(['calibrate', str(junk)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_constant_speed_log_is_refused(tmp_path):
    from rsr_ros.errors import UsageError
    from rsr_ros.logs.calibrate import fit_rates
    t = np.arange(100) * DT
    with pytest.raises(UsageError, match='separate'):
        fit_rates(t, t * SPEED, t, 100.0 - 1.3 * t)
