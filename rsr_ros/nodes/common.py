"""What every rsr_ros node's ``main`` does: init, spin, clean shutdown, one-line errors."""
from __future__ import annotations

import sys

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from rsr_ros.errors import RsrError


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


def declare_parameters(node, parameters: dict) -> None:
    """Declare ``{name: (default, ParameterDescriptor)}`` on ``node``."""
    for name, (default, descriptor) in parameters.items():
        node.declare_parameter(name, default, descriptor)


def parameter_values(node, parameters: dict, overrides=()) -> dict:
    """Current values of ``parameters``, with a pending set's ``overrides`` applied."""
    values = {name: node.get_parameter(name).value for name in parameters}
    values.update({p.name: p.value for p in overrides if p.name in parameters})
    return values


def labelled_array(label: str, values) -> Float64MultiArray:
    """A Float64MultiArray with one dimension labelled ``label`` (e.g. "R1|R4|R8")."""
    data = [float(v) for v in values]
    dim = MultiArrayDimension(label=label, size=len(data), stride=len(data))
    return Float64MultiArray(layout=MultiArrayLayout(dim=[dim], data_offset=0), data=data)


def shutdown() -> None:
    """``rclpy.try_shutdown()``, tolerating the SIGINT handler's concurrent shutdown.

    rclpy's signal handler shuts the default context down from another thread; between
    try_shutdown's ``ok()`` check and its own ``shutdown()`` that can already have
    happened, which rcl reports as an error although the context is down, as wanted.
    rclpy raises it as its RCLError, a RuntimeError with no public name.
    """
    try:
        rclpy.try_shutdown()
    except RuntimeError:
        if rclpy.ok():
            raise


def spin_main(name: str, factory, args=None) -> int:
    """Run the node ``factory()`` until SIGINT or external shutdown.

    Returns 0 on a clean stop, 2 (with one line on stderr, no traceback) when the node
    cannot start: an invalid parameter, bundle or config.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = factory()
        rclpy.spin(node)
    except (RsrError, ParameterException) as exc:
        print(f'{name}: error: {exc}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        shutdown()
    return code
