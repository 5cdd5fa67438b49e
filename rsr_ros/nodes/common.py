"""What every rsr_ros node's ``main`` does: init, spin, clean shutdown, one-line errors."""
from __future__ import annotations

import copy
import signal
import sys
import threading

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSPolicyKind, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout
import yaml

from rsr_ros.errors import RsrError, UsageError

#: s between two looks at the stop flag when a node handles SIGINT / SIGTERM itself.
SIGNAL_POLL_S = 0.1
#: Largest --params-file read (a node's parameters: a few KiB).
MAX_PARAMS_FILE_BYTES = 1024 * 1024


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
#: The QoS policies every endpoint lets parameters override:
#: ``qos_overrides./<topic>.<publisher|subscription>.<history|depth|reliability|durability>``.
OVERRIDABLE_POLICIES = (QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH, QoSPolicyKind.RELIABILITY,
                        QoSPolicyKind.DURABILITY)


def qos_overrides(entity_id: str | None = None) -> QoSOverridingOptions:
    """``QoSOverridingOptions`` for an endpoint (``entity_id`` tells two endpoints of one
    topic in one node apart)."""
    return QoSOverridingOptions(list(OVERRIDABLE_POLICIES), entity_id=entity_id)


def publisher(node, kind, topic: str, qos: QoSProfile, **kwargs):
    """``node.create_publisher`` whose QoS parameters may override (:func:`qos_overrides`).

    rclpy writes the overridden policies into the profile object it is given
    (``qos_overriding_options._override_qos_policy_with_param``), so each endpoint gets a
    copy: an override of one topic must not change a shared profile (STREAM_QOS, rclpy's
    ``qos_profile_sensor_data``) for every endpoint made after it.
    """
    return node.create_publisher(kind, topic, copy.copy(qos),
                                 qos_overriding_options=qos_overrides(), **kwargs)


def subscription(node, kind, topic: str, callback, qos: QoSProfile, **kwargs):
    """``node.create_subscription`` with overridable QoS, on a copy of ``qos`` (as
    :func:`publisher`)."""
    return node.create_subscription(kind, topic, callback, copy.copy(qos),
                                    qos_overriding_options=qos_overrides(), **kwargs)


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


def params_files(args) -> list[str]:
    """The ``--params-file`` paths in the ``--ros-args`` part of a command line."""
    out, in_ros = [], False
    args = list(args or ())
    for i, arg in enumerate(args):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file' and i + 1 < len(args):
            out.append(args[i + 1])
    return out


def check_params_file(path: str) -> None:
    """Raise a one-line UsageError unless ``path`` is a YAML map of node → parameters.

    rcl would reject it too, but from ``rclpy.init`` with its own error log line; checked
    first, a missing, binary or malformed file names itself and the problem.
    """
    try:
        with open(path, 'rb') as handle:
            raw = handle.read(MAX_PARAMS_FILE_BYTES + 1)
    except OSError as exc:
        raise UsageError(f'--params-file {path}: {exc.strerror}') from None
    if len(raw) > MAX_PARAMS_FILE_BYTES:
        raise UsageError(f'--params-file {path}: larger than {MAX_PARAMS_FILE_BYTES} bytes')
    try:
        data = yaml.safe_load(raw.decode('utf-8'))
    except UnicodeDecodeError:
        raise UsageError(f'--params-file {path}: not a UTF-8 text file') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise UsageError(f'--params-file {path}: not valid YAML{where}') from None
    if not isinstance(data, dict) or not all(
            isinstance(v, dict) and _has_parameters(v) for v in data.values()):
        raise UsageError(f'--params-file {path}: expected node names mapping to '
                         f'ros__parameters')


def _has_parameters(entry: dict, depth: int = 0) -> bool:
    if 'ros__parameters' in entry:
        return isinstance(entry['ros__parameters'], dict)
    return depth < 8 and bool(entry) and all(
        isinstance(v, dict) and _has_parameters(v, depth + 1) for v in entry.values())


def non_ros_args(args) -> list[str]:
    """``args`` without the ``--ros-args`` part (checked: a bad one is a UsageError)."""
    for path in params_files(args):
        check_params_file(path)
    try:
        return rclpy.utilities.remove_ros_args(args)
    except (RuntimeError, ValueError) as exc:     # RCLInvalidROSArgsError
        text = str(exc).splitlines()[0].split(', at /')[0] if str(exc) else type(exc).__name__
        raise UsageError(f'bad --ros-args: {text}') from None


def init(args=None, handle_signals: bool = True) -> None:
    """``rclpy.init`` with bad ``--ros-args`` as a one-line UsageError (exit 2)."""
    for path in params_files(sys.argv if args is None else args):
        check_params_file(path)
    options = SignalHandlerOptions.ALL if handle_signals else SignalHandlerOptions.NO
    try:
        rclpy.init(args=args, signal_handler_options=options)
    except (RuntimeError, ValueError) as exc:     # rclpy's RCLError has no public name
        text = str(exc).splitlines()[0].split(', at /')[0] if str(exc) else type(exc).__name__
        raise UsageError(f'bad --ros-args: {text}') from None


def _quiet_signals() -> None:
    """Ignore further SIGINT/SIGTERM: the node is stopping; a second signal during the
    clean-up must not raise a KeyboardInterrupt traceback out of it."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


def spin_main(name: str, factory, args=None, own_signals: bool = False) -> int:
    """Run the node ``factory()`` until SIGINT, SIGTERM or external shutdown.

    Returns 0 on a clean stop, 2 (with one line on stderr, no traceback) when the node
    cannot start: an invalid parameter, bundle or config.  rclpy's signal handlers (SIGINT
    and SIGTERM, installed even where SIGINT was inherited as ignored, as in a background
    job of a script) shut the context down from another thread; a callback or the
    executor that meets the dead context then raises rclpy's RCLError (a RuntimeError):
    after a shutdown that is the stop asked for, not an error.

    ``own_signals``: rclpy installs no handlers; SIGINT and SIGTERM set a flag the spin
    looks at every SIGNAL_POLL_S, and the node is destroyed while its context is still up,
    so it can still talk (switcher_node cancels its NavigateToPose goal).
    """
    stop = threading.Event()
    if own_signals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    try:
        init(args, handle_signals=not own_signals)
    except UsageError as exc:
        print(f'{name}: error: {exc}', file=sys.stderr)
        return exc.exit_code
    node = None
    code = 0
    # the executor exists before the node: a signal while the node starts must not leave a
    # half-made executor (rclpy.spin makes its own), whose __del__ prints a traceback
    executor = SingleThreadedExecutor()
    try:
        node = factory()
        executor.add_node(node)
        if own_signals:
            while not stop.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=SIGNAL_POLL_S)
        else:
            executor.spin()
    except (RsrError, ParameterException) as exc:
        print(f'{name}: error: {exc}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():
            raise                       # a real error, not the shutdown race
    finally:
        _quiet_signals()
        try:
            executor.shutdown()
            if node is not None:
                node.destroy_node()
        except RuntimeError:
            if rclpy.ok():
                raise
        shutdown()
    return code
