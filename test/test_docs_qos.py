"""The QoS depths README.md and docs/ state are the ones the nodes use (they drifted once)."""
import re

from conftest import REPO
import pytest

from rsr_ros.nodes.qos import EVENT_QOS, OBSERVATION_QOS, STATE_QOS, STREAM_QOS

#: (document, pattern whose group is the depth it states, the profile the nodes use); the
#: documents' whitespace is collapsed first, so wrapped lines match.
CLAIMS = [
    ('README.md', r'\*state\* = RELIABLE \+ TRANSIENT_LOCAL depth (\d+)', STATE_QOS),
    ('README.md', r'\*stream\* = RELIABLE \+ VOLATILE depth (\d+)', STREAM_QOS),
    ('README.md', r'\| `human_observation` \| [^|]+ \| events \((\d+)\)', OBSERVATION_QOS),
    ('README.md', r'\| `switch_event` \| [^|]+ \| events \((\d+)\)', EVENT_QOS),
    ('docs/ros.md', r'"state" = RELIABLE \+ TRANSIENT_LOCAL, depth (\d+)', STATE_QOS),
    ('docs/ros.md', r'"stream" = RELIABLE \+ VOLATILE, depth (\d+)', STREAM_QOS),
    ('docs/ros.md', r'"events" = RELIABLE \+ VOLATILE, depth (\d+)', EVENT_QOS),
    ('docs/ros.md', r'"observations" = RELIABLE \+ VOLATILE, depth (\d+)', OBSERVATION_QOS),
    ('docs/sim.md', r'\| `odom` \| [^|]+ \| RELIABLE, VOLATILE, depth (\d+)', STREAM_QOS),
    ('docs/sim.md', r'\| `battery_state` \| [^|]+ \| RELIABLE, VOLATILE, depth (\d+)', STREAM_QOS),
    ('docs/sim.md', r'\| `human_observation` \| [^|]+ \| RELIABLE, VOLATILE, depth (\d+)',
     OBSERVATION_QOS),
    ('docs/belief.md', r'\| `/human_observation` \| [^|]+ \| RELIABLE, VOLATILE, depth (\d+)',
     OBSERVATION_QOS),
]


@pytest.mark.parametrize('doc, pattern, profile', CLAIMS,
                         ids=[f'{doc}:{pattern[:40]}' for doc, pattern, _ in CLAIMS])
def test_documented_depth_is_the_nodes_depth(doc, pattern, profile):
    text = ' '.join((REPO / doc).read_text(encoding='utf-8').split())
    stated = re.findall(pattern, text)
    assert stated, f'{doc} no longer states this depth: {pattern}'
    assert {int(d) for d in stated} == {profile.depth}, f'{doc}: {pattern}'
