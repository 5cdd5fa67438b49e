"""Write an in-process run as the MCAP the ROS loop records (same topics, types, contents):
the pose on ``/amcl_pose`` in ``map``, the battery on ``/battery_state``, stamped observations.

Messages are CDR-encoded from the ``.msg`` definitions (``mcap_ros2``'s dynamic encoder), so
no rclpy is needed; log time = sim time, as the recorder's with ``use_sim_time``.  The outputs
are written the way switcher_node publishes them: ``/goal_pose`` (PoseStamped in ``map``) and
``/goal_room`` when the room goal changes, ``/active_strategy`` (Int32, ρ number) when the
strategy changes, one ``/decision`` record per runtime decision.  For a viewer: ``/map``
and ``/map_markers`` once at t = 0, ``/markers`` (goal, belief, strategy) on every change
(rsr_ros.sim.mapgrid / markers, as sim_node publishes them).
"""
from __future__ import annotations

import functools
import math

from rsr_ros.domains.service_robot.floorplan import FloorPlan
from rsr_ros.logs import msgdefs
from rsr_ros.logs.replay import ACTIVE_BASE
from rsr_ros.logs.writer import McapWriter, qos_profile
from rsr_ros.runtime import wire
from rsr_ros.sim import markers
from rsr_ros.sim.mapgrid import OccupancyMap

LATCHED = [qos_profile(durability='transient_local', depth=1)]
STREAM = [qos_profile(depth=10)]
#: The topics written, as the nodes publish them (rsr_ros.runtime.wire), with the QoS they
#: offer (docs/ros.md): topic → (type, offered QoS).
TOPICS = {topic.absolute: (topic.msg_type, qos) for topic, qos in (
    (wire.CLOCK, [qos_profile(depth=1)]),
    (wire.AMCL_POSE, STREAM),
    (wire.BATTERY_STATE, STREAM),
    (wire.HUMAN_OBSERVATION, [qos_profile(depth=50)]),
    (wire.HUMAN_TRUTH, LATCHED),
    (wire.BELIEF, LATCHED),
    (wire.GOAL_POSE, LATCHED),
    (wire.GOAL_ROOM, LATCHED),
    (wire.ACTIVE_STRATEGY, LATCHED),
    (wire.DECISION, [qos_profile(depth=100)]),
    (wire.MAP, LATCHED),
    (wire.MAP_MARKERS, LATCHED),
    (wire.MARKERS, LATCHED),
    (wire.STRATEGY_LIBRARY, [qos_profile(depth=100)]),
    (wire.BELIEF_FORECAST, LATCHED),
)}


@functools.lru_cache(maxsize=None)
def encoder(type_name: str):
    """CDR encoder (dict → bytes) for ``pkg/msg/Type`` from its installed definition."""
    from mcap_ros2._dynamic import serialize_dynamic
    return serialize_dynamic(type_name, msgdefs.full_definition(type_name))[type_name]


def _stamp(t: float) -> dict:
    sec = int(math.floor(t))
    return {'sec': sec, 'nanosec': min(999_999_999, int(round((t - sec) * 1e9)))}


def write_run(result, path: str, floorplan: FloorPlan | None = None) -> str:
    """Write a switching-policy :class:`LoopResult` (its inputs, decisions, truths and, with
    the strategy library, its ``library`` messages as (t, message) and ``forecast`` inputs)
    to ``path``; returns the path.  ``floorplan`` (default: the packaged one, the demo's)
    draws the map and markers."""
    fp = floorplan or FloorPlan.from_file()
    with McapWriter(path) as w:
        for topic, (type_name, qos) in TOPICS.items():
            w.add_topic(topic, type_name, qos)

        def put(topic, t, msg):
            w.write(topic, encoder(TOPICS[topic][0])(msg), int(round(t * 1e9)))
        put(wire.MAP.absolute, 0.0, {'header': {'stamp': _stamp(0.0), 'frame_id': 'map'},
                                     **OccupancyMap(fp).grid_fields()})
        put(wire.MAP_MARKERS.absolute, 0.0, {'markers': markers.static_markers(fp)})
        shown = {'goal': None, 'belief': None, 'strategy': None}

        def draw(t, **changes):
            shown.update(changes)
            put(wire.MARKERS.absolute, t, {'markers': markers.state_markers(fp, t, **shown)})
        truths = list(result.truths)
        library = list(getattr(result, 'library', ()))
        decisions = iter(result.decisions)
        goal = active = None

        def outputs(t, d, seq):
            nonlocal goal, active
            put(wire.DECISION.absolute, t, {'data': wire.decision_record(d, seq)})
            g = d['goal']
            if goal != (g['x'], g['y']):
                goal = (g['x'], g['y'])
                put(wire.GOAL_POSE.absolute, t,
                    {'header': {'stamp': _stamp(t), 'frame_id': 'map'},
                     'pose': {'position': {'x': g['x'], 'y': g['y']}, 'orientation': {'w': 1.0}}})
                put(wire.GOAL_ROOM.absolute, t, {'data': g['room']})
                draw(t, goal=goal)
            if active != d['active']:
                active = d['active']
                put(wire.ACTIVE_STRATEGY.absolute, t, {'data': active + ACTIVE_BASE})
                draw(t, strategy=f'ρ{active + ACTIVE_BASE}')
        seq = 0

        def take(n, t):
            nonlocal seq
            for _ in range(n):
                outputs(t, next(decisions), seq)
                seq += 1
        take(1, 0.0)    # the runtime's start record
        for index, count in result.trace:
            kind, t, *args = result.inputs[index]
            while library and library[0][0] <= t:
                put(wire.STRATEGY_LIBRARY.absolute, library[0][0],
                    {'data': wire.library_record(library.pop(0)[1])})
            while truths and truths[0][0] <= t:
                put(wire.HUMAN_TRUTH.absolute, truths[0][0], {'data': truths.pop(0)[1]})
            if kind == 'pose':
                put(wire.CLOCK.absolute, t, {'clock': _stamp(t)})
                put(wire.AMCL_POSE.absolute, t,
                    {'header': {'stamp': _stamp(t), 'frame_id': 'map'},
                     'pose': {'pose': {'position': {'x': args[0], 'y': args[1]},
                                       'orientation': {'w': 1.0}}}})
            elif kind == 'battery':
                put(wire.BATTERY_STATE.absolute, t,
                    {'header': {'stamp': _stamp(t), 'frame_id': 'base_link'},
                     'percentage': args[0] / 100.0, 'present': True})
            elif kind == 'observation':
                room, seen = args
                put(wire.HUMAN_OBSERVATION.absolute, t,
                    {'data': wire.format_stamped_observation(room, seen, t)})
            elif kind == 'belief':
                p, rooms = args
                dim = {'label': wire.encode_layout(rooms), 'size': len(p), 'stride': len(p)}
                put(wire.BELIEF.absolute, t,
                    {'layout': {'dim': [dim], 'data_offset': 0}, 'data': list(p)})
                draw(t, belief=dict(zip(rooms, (float(q) for q in p))))
            elif kind == 'forecast':
                points, rooms = args
                put(wire.BELIEF_FORECAST.absolute, t, wire.forecast_fields(points, rooms))
            take(count, t)
        for t, message in library:
            put(wire.STRATEGY_LIBRARY.absolute, t, {'data': wire.library_record(message)})
    return path
