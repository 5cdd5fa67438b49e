"""The QoS profiles of the loop's endpoints (DESIGN.md), and endpoints whose QoS parameters
may override (``qos_overrides./<topic>.<publisher|subscription>.<policy>``)."""
from __future__ import annotations

import copy
import os

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, QoSPolicyKind, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions


def _reliable(depth: int, latched: bool = False) -> QoSProfile:
    durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, durability=durability)


#: State that late joiners need (goal, belief, active strategy, bounds, the human's room):
#: RELIABLE + TRANSIENT_LOCAL, depth 1 (DESIGN.md).
STATE_QOS = _reliable(1, latched=True)
#: Robot streams (odom, battery): RELIABLE + VOLATILE, depth 50, not ROS's usual 10.  The
#: simulator publishes at 20 Hz of *simulated* time, but the loop runs it at
#: real_time_factor 20 (400 readings/s of wall time per topic) or as fast as it can, in
#: batches; depth 10 would hold 25 ms of them while a subscriber's callback runs, and
#: replay needs every reading that made a step.
STREAM_QOS = _reliable(50)
#: Observation events: none may be lost (a "seen" ends a round; a reveal is a game input).
OBSERVATION_QOS = _reliable(50)
#: Switch events: deep enough for one input's burst of steps.
EVENT_QOS = _reliable(100)
#: Decision records: latched as well, so a recorder that joins late still gets the start
#: record and every decision since (replay aligns them by ``seq``).
DECISION_QOS = _reliable(100, latched=True)
#: /clock: RELIABLE depth 1 (compatible with rclpy's best-effort time source).
CLOCK_QOS = _reliable(1)
#: Sensor *subscriptions* (pose, battery): BEST_EFFORT + VOLATILE like SensorDataQoS
#: (REP 2003), so best-effort sensor publishers (TurtleBot3's battery_state) and reliable
#: ones (AMCL's amcl_pose, the sim) both match; depth 50 as STREAM_QOS, not SensorDataQoS's
#: 5 (the simulator runs 20x real time).
SENSOR_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
#: State *subscriptions* (belief, goal_pose): RELIABLE + VOLATILE, so a default-QoS
#: (volatile) publisher matches as well as a latched one; a volatile reader gets no
#: history, so the publishers re-publish (belief_node periodically, the switcher's goal
#: on every new match and periodically).
STATE_SUB_QOS = _reliable(1)
#: Lock-step acknowledgements: RELIABLE + TRANSIENT_LOCAL (a late subscriber gets each
#: node's latest), depth 100, not 1: a keyless topic's reader history is shared by all
#: writers, so at depth 1 a burst of switcher acks would overwrite belief_node's before it
#: is read.
ACK_QOS = _reliable(100, latched=True)
#: The QoS policies every endpoint lets parameters override:
#: ``qos_overrides./<topic>.<publisher|subscription>.<history|depth|reliability|durability>``.
OVERRIDABLE_POLICIES = (QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH, QoSPolicyKind.RELIABILITY,
                        QoSPolicyKind.DURABILITY)


#: Environment variable: ``0`` leaves rclpy's default QoS-event handlers (the incompatible
#: QoS / type warnings) off the endpoints made here.  Each is a waitable that rclpy's
#: executor polls at every wake-up: in a node with many endpoints they double the cost of
#: each message.  The lock-stepped loop, whose QoS the launcher sets, runs with it.
QOS_EVENTS_ENV = 'RSR_ROS_QOS_EVENTS'


def _events(kind, kwargs: dict) -> dict:
    """``kwargs`` with the default event handlers dropped when QOS_EVENTS_ENV is 0."""
    if os.environ.get(QOS_EVENTS_ENV, '').strip() != '0':
        return kwargs
    callbacks = kwargs.get('event_callbacks') or kind()
    callbacks.use_default_callbacks = False
    return {**kwargs, 'event_callbacks': callbacks}


def qos_overrides(entity_id: str | None = None) -> QoSOverridingOptions:
    """``QoSOverridingOptions`` for an endpoint (``entity_id`` tells two endpoints of one
    topic in one node apart)."""
    return QoSOverridingOptions(list(OVERRIDABLE_POLICIES), entity_id=entity_id)


def publisher(node, kind, topic: str, qos: QoSProfile, **kwargs):
    """A publisher whose QoS parameters may override (:func:`qos_overrides`); on a
    lifecycle node a lifecycle publisher, which publishes only while the node is active.

    rclpy writes the overridden policies into the profile object it is given
    (``qos_overriding_options._override_qos_policy_with_param``), so each endpoint gets a
    copy: an override of one topic must not change a shared profile (STREAM_QOS, rclpy's
    ``qos_profile_sensor_data``) for every endpoint made after it.
    """
    create = getattr(node, 'create_lifecycle_publisher', node.create_publisher)
    return create(kind, topic, copy.copy(qos), qos_overriding_options=qos_overrides(),
                  **_events(PublisherEventCallbacks, kwargs))


def subscription(node, kind, topic: str, callback, qos: QoSProfile, **kwargs):
    """``node.create_subscription`` with overridable QoS, on a copy of ``qos`` (as
    :func:`publisher`)."""
    return node.create_subscription(kind, topic, callback, copy.copy(qos),
                                    qos_overriding_options=qos_overrides(),
                                    **_events(SubscriptionEventCallbacks, kwargs))
