"""One source for topic names (issue 16, deliverable 4): rsr_ros.runtime.wire.TOPICS.

The nodes create no endpoint on a literal name, every endpoint they create is in the table,
the docs' topic tables name only the table's topics with the table's types (README.md's
names every one), and the recorded-topic list exists once (wire.RECORDED_TOPICS): the
recorder's default, the params file and the demo launcher agree with it.
"""
import ast
import re

from conftest import REPO, RosHarness
from rclpy.parameter import Parameter
import yaml

from rsr_ros.apps.loop import launcher
from rsr_ros.logs import msgdefs
from rsr_ros.nodes.belief_node import BeliefNode
from rsr_ros.nodes.recorder_node import RecorderNode
from rsr_ros.nodes.sim_node import SimNode
from rsr_ros.nodes.switcher_node import SwitcherNode
from rsr_ros.runtime import wire

#: Endpoint factories and the index of their topic argument.
ENDPOINT_CALLS = {'create_publisher': 1, 'create_lifecycle_publisher': 1,
                  'create_subscription': 1, 'publisher': 2, 'subscription': 2}
#: Documents whose tables with a "topic" and a "type" column list topics.
TOPIC_DOCS = ('README.md', 'docs/ros.md', 'docs/sim.md', 'docs/belief.md')
#: Endpoints rclpy itself creates on every node (and a lifecycle node's transition events).
RCLPY_TOPICS = {'/rosout', '/parameter_events'}
TABLE = {t.absolute: t for t in wire.TOPICS}


def test_the_table_names_each_topic_once_with_a_declared_type():
    names = [t.name for t in wire.TOPICS]
    assert len(names) == len(set(names)) == len(TABLE)
    for topic in wire.TOPICS:
        assert msgdefs.allowed_type(topic.msg_type)[1] == topic.msg_type.rsplit('/', 1)[1]
        assert topic.absolute == '/' + topic.name.lstrip('/')
    assert set(wire.INPUT_TOPICS) <= set(TABLE) and wire.DECISION_TOPIC in TABLE
    assert set(wire.LEGACY_INPUT_TOPICS) <= set(TABLE)
    assert '/battery' not in TABLE and '/goal' not in TABLE       # retired names
    assert set(wire.RECORDED_TOPICS) == {t.absolute for t in wire.TOPICS if t.recorded}
    assert wire.LOCK_STEP.absolute not in wire.RECORDED_TOPICS


def endpoint_literals(path):
    """(line, call, literal) for every endpoint created on a string literal in ``path``."""
    tree = ast.parse(path.read_text(encoding='utf-8'))
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = getattr(node.func, 'attr', getattr(node.func, 'id', None))
        index = ENDPOINT_CALLS.get(name)
        if index is not None and len(node.args) > index and \
                isinstance(node.args[index], ast.Constant) and \
                isinstance(node.args[index].value, str):
            yield node.lineno, name, node.args[index].value


def test_the_nodes_create_no_endpoint_on_a_literal_name():
    found = [(path.name, *hit) for path in sorted((REPO / 'rsr_ros' / 'nodes').glob('*.py'))
             for hit in endpoint_literals(path)]
    assert found == []


def test_the_check_sees_a_literal(tmp_path):
    fake = tmp_path / 'fake.py'
    fake.write_text("def f(node):\n    publisher(node, String, 'goal', QOS)\n"
                    '    node.create_subscription(String, wire.BELIEF.name, cb, QOS)\n')
    assert list(endpoint_literals(fake)) == [(2, 'publisher', 'goal')]


def test_every_endpoint_of_the_nodes_is_in_the_table(tmp_path):
    ros = RosHarness()
    try:
        nodes = [
            SimNode(context=ros.context, parameter_overrides=[
                Parameter('lock_step', value=True), Parameter('scan_rate', value=0.0)]),
            BeliefNode(context=ros.context,
                       parameter_overrides=[Parameter('lock_step', value=True)]),
            SwitcherNode(context=ros.context,
                         parameter_overrides=[Parameter('restore_on_start', value=False)]),
            SwitcherNode(context=ros.context, namespace='odom_source', parameter_overrides=[
                Parameter('pose_source', value='odom'),
                Parameter('restore_on_start', value=False)]),
            RecorderNode(context=ros.context, parameter_overrides=[
                Parameter('output', value=str(tmp_path / 'run.mcap'))])]
        for node in nodes:
            ros.add(node)
        names = {(node.get_name(), e.topic_name) for node in nodes
                 for e in [*node.publishers, *node.subscriptions]}
    finally:
        ros.close()
    namespaced = {(n, t.replace('/odom_source', '', 1)) for n, t in names}
    own = {(n, t) for n, t in namespaced
           if t not in RCLPY_TOPICS and not t.endswith('/transition_event')}
    assert {t for _, t in own} <= set(TABLE), own
    assert ('switcher_node', wire.ODOM.absolute) in own            # pose_source odom
    assert ('switcher_node', wire.AMCL_POSE.absolute) in own       # and amcl
    assert ('sim_node', wire.LOCK_STEP.absolute) in own


def topic_tables(text):
    """The rows ([names], [types]) of every markdown table whose header starts
    ``| topic | type |``; names and types are the backticked words of the first two cells."""
    rows, header = [], None
    for line in text.splitlines():
        if not line.startswith('|'):
            header = None
            continue
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if header is None:
            header = cells
        elif header[:2] == ['topic', 'type'] and not set(cells[0]) <= set('-: '):
            rows.append((re.findall(r'`([^`]+)`', cells[0]),
                         re.findall(r'`([^`]+)`', cells[1])))
    return rows


def type_forms(msg_type):
    """How a doc may write ``pkg/msg/Type``: so, as ``pkg/Type``, or as ``Type``."""
    package, _, name = msg_type.split('/')
    return {msg_type, f'{package}/{name}', name}


def test_the_docs_topic_tables_agree_with_the_table():
    for doc in TOPIC_DOCS:
        rows = topic_tables((REPO / doc).read_text(encoding='utf-8'))
        assert rows, f'{doc}: no topic table found'
        named = set()
        for names, types in rows:
            topics = [TABLE.get('/' + n.lstrip('/')) for n in names]
            assert names and None not in topics, f'{doc}: {names} not all in wire.TOPICS'
            wanted = [type_forms(t.msg_type) for t in topics]
            for given in types:
                assert any(given in forms for forms in wanted), f'{doc}: {names}: {given}'
            if types:
                assert all(forms & set(types) for forms in wanted), f'{doc}: {names}: {types}'
            named |= {t.absolute for t in topics}
        if doc == 'README.md':              # the one table of every topic
            assert named == set(TABLE), set(TABLE) ^ named


def test_the_parser_sees_a_wrong_type_and_an_unknown_topic():
    text = ('| topic | type | QoS |\n|---|---|---|\n| `odom` | `nav_msgs/Odometry` | x |\n'
            '| `scan`, `map` | `LaserScan`, `OccupancyGrid` | y |\n| `battery` | `X` | z |\n')
    assert topic_tables(text) == [(['odom'], ['nav_msgs/Odometry']),
                                  (['scan', 'map'], ['LaserScan', 'OccupancyGrid']),
                                  (['battery'], ['X'])]
    assert 'nav_msgs/Odometry' in type_forms(wire.ODOM.msg_type)
    assert 'nav_msgs/Odometry' not in type_forms(wire.AMCL_POSE.msg_type)
    assert '/battery' not in TABLE


def test_the_recorded_topics_exist_once():
    params = yaml.safe_load((REPO / 'config' / 'recorder_node.yaml').read_text())
    listed = params['recorder']['ros__parameters'].get('topics')
    assert listed is None or list(listed) == list(wire.RECORDED_TOPICS)
    skipped = {t.absolute for t in launcher.NOT_RECORDED}
    assert skipped < set(wire.RECORDED_TOPICS)
    assert launcher.TOPICS == [t for t in wire.RECORDED_TOPICS if t not in skipped]
    waits = [item.rpartition(':')[0] for item in launcher.WAIT_FOR_SUBSCRIBERS.split(',')]
    assert set(waits) <= set(launcher.TOPICS) and set(wire.INPUT_TOPICS) <= set(waits)


def test_the_recorder_records_the_table_by_default(tmp_path):
    ros = RosHarness()
    try:
        node = ros.add(RecorderNode(context=ros.context, parameter_overrides=[
            Parameter('output', value=str(tmp_path / 'run.mcap'))]))
        assert list(node.get_parameter('topics').value) == list(wire.RECORDED_TOPICS)
        assert wire.DECISION_TOPIC in node.get_parameter('topics').value
    finally:
        ros.close()
