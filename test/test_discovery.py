"""Discovery and domains: the demo and benchmarks stay on this machine and keep a user's
ROS_DOMAIN_ID; the nodes (and ``rsr replay --publish``) respect the environment."""
from pathlib import Path

import pytest

from rsr_ros.apps.loop import launcher
from rsr_ros.errors import UsageError

NODES = Path(__file__).resolve().parents[1] / 'rsr_ros' / 'nodes'
CLI = Path(__file__).resolve().parents[1] / 'rsr_ros' / 'apps' / 'cli.py'


def test_loop_keeps_a_users_domain_and_stays_on_localhost(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '42')
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    env = launcher.loop_env()
    assert env['ROS_DOMAIN_ID'] == '42'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_loop_picks_a_domain_when_none_is_set(monkeypatch):
    monkeypatch.delenv('ROS_DOMAIN_ID', raising=False)
    assert 1 <= launcher.domain_id() <= 100
    monkeypatch.setenv('ROS_DOMAIN_ID', '')
    assert 1 <= launcher.domain_id() <= 100


@pytest.mark.parametrize('value', ['x', '-1', '233', '1.5'])
def test_an_invalid_domain_is_a_usage_error(monkeypatch, value):
    monkeypatch.setenv('ROS_DOMAIN_ID', value)
    with pytest.raises(UsageError, match='ROS_DOMAIN_ID'):
        launcher.domain_id()


def test_nodes_and_the_cli_leave_discovery_to_the_environment():
    """A robot talks to other hosts: no node (nor rsr itself) sets the discovery range."""
    for path in [*NODES.glob('*.py'), CLI]:
        text = path.read_text(encoding='utf-8')
        assert 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in text, path
        assert 'ROS_DOMAIN_ID' not in text, path
