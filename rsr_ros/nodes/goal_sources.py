"""Is the switcher the only source of goals?  A second switcher (or any other node) that
publishes on the same ``goal_pose`` sends the navigator goals the strategy never chose, so
the game no longer describes the robot: switcher_node reports it as an ERROR status on
``/diagnostics`` (checked on a timer from the ROS graph, ``get_publishers_info_by_topic``).
"""
from __future__ import annotations

#: Seconds (steady clock) between two looks at the graph.
GRAPH_CHECK_S = 1.0
#: Publishers named in the status text; the rest are counted.
SHOWN_PUBLISHERS = 3


def node_name(namespace: str, name: str) -> str:
    """The fully qualified name of a node ("/ns/name", "/name" in the root namespace)."""
    return f'{namespace.rstrip("/")}/{name}'


def other_publishers(node, topic: str) -> list[str]:
    """The nodes other than ``node`` with a publisher on ``topic`` (as ``node`` resolves
    it: namespace and remappings), by fully qualified name."""
    infos = node.get_publishers_info_by_topic(node.resolve_topic_name(topic))
    me = node.get_fully_qualified_name()
    return sorted({node_name(i.node_namespace, i.node_name) for i in infos} - {me})


class GoalSources:
    """The "goal sources" status of ``node`` for its goal topic ``topic``."""

    def __init__(self, node, topic: str):
        self._node, self._topic = node, topic
        self.others: list[str] = []

    def check(self) -> bool:
        """Look at the graph; True when the set of other publishers changed (an ERROR is
        logged when one appears)."""
        others = other_publishers(self._node, self._topic)
        if others == self.others:
            return False
        self.others = others
        level, text = self.status()
        if level == 'ERROR':
            self._node.get_logger().error(text)
        return True

    def status(self) -> tuple[str, str]:
        """('OK' | 'ERROR', why) for ``/diagnostics``."""
        topic = self._node.resolve_topic_name(self._topic)
        if not self.others:
            return 'OK', f'the only publisher on {topic}'
        shown = ', '.join(self.others[:SHOWN_PUBLISHERS])
        more = len(self.others) - SHOWN_PUBLISHERS
        shown += f' and {more} more' if more > 0 else ''
        return 'ERROR', (f'{topic} has another publisher ({shown}): a second switcher or goal '
                         f'source sends the navigator goals no strategy chose')
