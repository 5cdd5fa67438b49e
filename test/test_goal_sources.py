"""Two switchers on one graph (issue 19, item 6): each sees the other's goal_pose publisher
and reports an ERROR status ``goal sources`` on /diagnostics, naming it; OK again once the
other is gone.  A switcher in another namespace publishes another topic: no conflict.
"""
from conftest import RosHarness, switcher_parameters
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import rclpy
from rclpy.parameter import Parameter

from rsr_ros.nodes.goal_sources import GoalSources, node_name
from rsr_ros.nodes.qos import EVENT_QOS
from rsr_ros.nodes.switcher_node import SwitcherNode

#: Seconds to wait for discovery and a graph check.
WAIT_S = 20.0


def second_switcher(r, name: str, namespace: str | None = None) -> SwitcherNode:
    """A switcher named ``name`` (remapped) on the harness's context."""
    values = switcher_parameters((r.config, r.bundle))
    args = ['--ros-args', '-r', f'__node:={name}']
    if namespace:
        args += ['-r', f'__ns:={namespace}']
    return r.add(SwitcherNode(context=r.context, cli_args=args,
                              parameter_overrides=[Parameter(k, value=v)
                                                   for k, v in values.items()]))


def goal_sources(statuses, node: str):
    """The last ``goal sources`` status of ``node`` in the received arrays, or None."""
    found = [s for a in statuses for s in a.status if s.name == f'{node}: goal sources']
    return found[-1] if found else None


def test_a_second_switcher_raises_an_error_diagnostic(files):
    r = RosHarness(WAIT_S, files)
    try:
        first = r.switcher()
        probe = r.add(rclpy.create_node('diagnostics_probe', context=r.context))
        got = []
        probe.create_subscription(DiagnosticArray, '/diagnostics', got.append, EVENT_QOS)
        r.spin_until(lambda: goal_sources(got, 'switcher_node') is not None, 'a first status')
        assert goal_sources(got, 'switcher_node').level == DiagnosticStatus.OK
        assert first._goal_sources.others == []
        other = second_switcher(r, 'switcher_b')
        r.spin_until(lambda: (s := goal_sources(got, 'switcher_node')) is not None
                     and s.level == DiagnosticStatus.ERROR, 'an ERROR on the first switcher')
        text = goal_sources(got, 'switcher_node').message
        assert '/goal_pose has another publisher (/switcher_b)' in text, text
        r.spin_until(lambda: (s := goal_sources(got, 'switcher_b')) is not None
                     and s.level == DiagnosticStatus.ERROR and '/switcher_node' in s.message,
                     'the second sees the first')
        # in another namespace it publishes /robot2/goal_pose: no conflict
        third = second_switcher(r, 'switcher_c', '/robot2')
        r.spin_until(lambda: goal_sources(got, 'switcher_c') is not None, 'the third status')
        assert goal_sources(got, 'switcher_c').level == DiagnosticStatus.OK
        assert first._goal_sources.others == ['/switcher_b']
        r.nodes.remove(other)
        r.executor.remove_node(other)
        other.destroy_node()
        r.spin_until(lambda: goal_sources(got, 'switcher_node').level == DiagnosticStatus.OK,
                     'OK once the second switcher is gone')
        assert third._goal_sources.others == []
    finally:
        r.close()


def test_the_status_names_the_others_and_counts_the_rest():
    class Graph:
        """A node whose graph holds the given publishers on goal_pose."""

        def __init__(self, names):
            self.names = names

        def resolve_topic_name(self, topic):
            return '/' + topic

        def get_fully_qualified_name(self):
            return '/switcher_node'

        def get_publishers_info_by_topic(self, topic):
            assert topic == '/goal_pose'
            return [type('Info', (), {'node_namespace': ns, 'node_name': n})
                    for ns, n in self.names]

        def get_logger(self):
            return type('Log', (), {'error': lambda self, text: None})()

    node = Graph([('/', 'switcher_node')])
    sources = GoalSources(node, 'goal_pose')
    assert not sources.check() and sources.status()[0] == 'OK'
    node.names += [('/', 'rviz'), ('/a', 'b'), ('/', 'c'), ('/', 'd')]
    assert sources.check()
    level, text = sources.status()
    assert level == 'ERROR' and '(/a/b, /c, /d and 1 more)' in text
    assert node_name('/', 'x') == '/x' and node_name('/ns', 'x') == '/ns/x'
