"""Bundle integrity (issue 10, finding 6): a tampered bundle is refused, and rebuilt.

A bundle with one action flipped loaded without complaint, ``rsr synth --if-stale`` kept it,
and switcher_node ran it.  Now every strategy (and the recovery strategy) is re-checked by
the independent checker against the domain when a bundle is used.
"""
import copy
import os
import subprocess
import sys

import numpy as np
import pytest

from rsr_ros.apps import cli
from rsr_ros.bundle import format as bundles
from rsr_ros.domains.integrity import check_bundle
from rsr_ros.domains.recovery import build_recovery, load_recovery, RecoveryGame
from rsr_ros.domains.synthesis import is_stale
from rsr_ros.errors import BundleError
from rsr_ros.runtime.mission import MissionRuntime, NONE

#: Seconds a refused switcher_node may take to exit.
EXIT_S = 60


def flipped(bundle, domain, i=0):
    """A copy of ``bundle`` whose strategy i plays an illegal output at the round start."""
    data = copy.deepcopy(dict(bundle))
    s = data['strategies'][i]
    act = bundles.decode_table(s['action'], 'action').copy()
    g = domain.round_start
    m = int(s['initial_memory'])
    illegal = [a for a in range(domain.game.num_outputs)
               if not domain.spec.sys_safe[g, NONE, a]]
    assert act[m, g, NONE] not in illegal
    act[m, g, NONE] = illegal[0]
    s['action'] = bundles.encode_table(act)
    return bundles.validate(data)            # the schema cannot see it


def test_a_flipped_action_is_refused_by_the_runtime_and_stale_for_synth(loaded, tmp_path):
    bundle, domain = loaded
    bad = flipped(bundle, domain, 1)
    with pytest.raises(BundleError, match=r'strategies\[1\] \(ρ2\) fails the independent'):
        MissionRuntime(bad, domain)
    path = str(tmp_path / 'bundle.json')
    bundles.save(path, dict(bad))
    assert 'integrity check' in is_stale(domain, path)
    check_bundle(domain, bundle)                        # the untouched bundle passes


def test_synth_if_stale_rebuilds_a_tampered_bundle(files, loaded, tmp_path):
    config, _ = files
    bundle, domain = loaded
    path = str(tmp_path / 'bundle.json')
    bundles.save(path, dict(flipped(bundle, domain)))
    assert cli.main(['synth', '--domain', 'service_robot', '--config', config, '--out', path,
                     '--if-stale']) == 0
    assert is_stale(domain, path) is None
    check_bundle(domain, bundles.load(path))


def test_switcher_node_refuses_a_tampered_bundle_with_one_line(files, loaded, tmp_path):
    config, _ = files
    bundle, domain = loaded
    path = tmp_path / 'bundle.json'
    bundles.save(str(path), dict(flipped(bundle, domain)))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run([sys.executable, '-m', 'rsr_ros.nodes.switcher_node', '--ros-args',
                           '-p', f'bundle:={path}', '-p', f'config:={config}'],
                          capture_output=True, text=True, timeout=EXIT_S, env=env)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'fails the independent checker' in lines[0], proc.stderr


def test_the_recovery_strategy_is_checked_and_required(loaded, tmp_path):
    bundle, domain = loaded
    data = copy.deepcopy(dict(bundle))
    rec = data['recovery']
    act = bundles.decode_table(rec['action'], 'recovery.action').copy()
    rg = RecoveryGame(domain)
    r = rg.state(domain.floorplan.node('R8_look'), rg.top)
    act[0, r, 0] = rg.CHARGE                     # "charge" away from the dock: illegal
    rec['action'] = bundles.encode_table(act)
    with pytest.raises(BundleError, match='recovery strategy fails the checker'):
        MissionRuntime(bundles.validate(data), domain)
    del data['recovery']                          # an older bundle: runs, but is stale
    path = str(tmp_path / 'bundle.json')
    bundles.save(path, data)
    assert MissionRuntime(bundles.load(path), domain)._recovery is None
    assert is_stale(domain, path) == 'it has no recovery strategy'
    data['recovery'] = dict(bundle['recovery'], levels=3)
    with pytest.raises(BundleError, match='levels × nodes'):
        bundles.validate(data)


def test_recovery_reaches_the_dock_from_the_lowest_physical_level(loaded):
    """The attractor's lowest level per waypoint is 1 + the levels of the cheapest path to
    the dock (battery > 0 on arrival), restated with Dijkstra on the floor plan."""
    bundle, domain = loaded
    entry = build_recovery(domain)
    rg, strategy, win = load_recovery(domain, entry)
    dist = domain.level_distance()[:, domain.dock]
    for node, name in enumerate(domain.floorplan.node_names):
        want = 0 if node == domain.dock else int(dist[node]) + 1
        assert entry['min_level'][name] == want, name
        assert win[rg.state(node, want)] and (want == 0 or not win[rg.state(node, want - 1)])
    assert bundle['recovery']['fingerprint'] == entry['fingerprint']
    docked = np.arange(rg.game.num_states) // (rg.top + 1) == rg.dock
    assert np.all(strategy.action[0, docked, 0] == rg.CHARGE)        # stays docked
