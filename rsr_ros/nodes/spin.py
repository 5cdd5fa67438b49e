"""What every rsr_ros node's ``main`` does: init, spin, clean shutdown, one-line errors."""
from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
import yaml

from rsr_ros.errors import RsrError, UsageError

#: Largest --params-file read (a node's parameters: a few KiB).
MAX_PARAMS_FILE_BYTES = 1024 * 1024
#: s between two looks at the stop flag when a node handles SIGINT / SIGTERM itself.
SIGNAL_POLL_S = 0.1
#: Environment variable: ``events`` spins the node on rclpy's EventsExecutor (C++: no wait
#: set rebuilt in Python for every callback); else the SingleThreadedExecutor.  rclpy
#: 7.1's EventsExecutor cannot call a callback with message info (the recorder's), and its
#: ``spin()`` never fires steady-clock timers: it is spun with ``spin_once`` here.
EXECUTOR_ENV = 'RSR_ROS_EXECUTOR'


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
    """``rclpy.init`` with rclpy's SIGINT/SIGTERM handlers (unless ``handle_signals`` is
    false); bad ``--ros-args`` as a one-line UsageError (exit 2)."""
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


def _after_shutdown(step) -> None:
    """``step()``; its RuntimeError (rclpy's RCLError) once the context is down is the stop
    asked for, not an error."""
    try:
        step()
    except RuntimeError:
        if rclpy.ok():
            raise


def make_executor():
    """The EventsExecutor of rclpy (experimental in rclpy 7.1; see :data:`EXECUTOR_ENV`)."""
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


def spin_main(name: str, factory, args=None, run=None) -> int:
    """Run the node ``factory()`` until SIGINT, SIGTERM or external shutdown: the ``main``
    of every node of the package.

    ``run(node, executor)``, if given, does the node's work instead of spinning (the
    player: a timed schedule, spinning the executor while it waits) and returns when done.
    ``node.destroy_node()`` runs on every stop (the recorder finalises its file there).
    Returns 0 on a clean stop, 2 (with one line on stderr, no traceback) when the node
    cannot start: an invalid parameter, bundle or config.

    A spun node handles SIGINT and SIGTERM itself (installed even where SIGINT was
    inherited as ignored, as in a background job of a script): a signal sets a flag the
    spin looks at every SIGNAL_POLL_S, the node is destroyed while its context is still
    up, so it can still talk (switcher_node cancels its NavigateToPose goal), and only
    then is the context shut down, from this thread.  rclpy's own handlers shut the
    context down from another thread while this one may be inside rcl (taking a message,
    creating a subscription): the recorder died of SIGSEGV that way (CI, stop 21).  The
    EventsExecutor (:data:`EXECUTOR_ENV`) logs a callback's exception instead of raising
    it, so there no callback may meet a dead context either.  With ``run`` rclpy's
    handlers shut the context down and ``run`` sees ``context.ok()`` go false; a callback
    or the executor that meets the dead context raises rclpy's RCLError (a RuntimeError),
    which after a shutdown is the stop asked for, not an error.
    """
    try:    # a crash in the C layers (rcl, the DDS) prints where each Python thread was
        faulthandler.enable()
    except (AttributeError, ValueError, OSError):
        pass    # stderr is no file here (a caller captures it): nothing to print to
    stop = threading.Event()
    events = run is None and os.environ.get(EXECUTOR_ENV, '').strip() == 'events'

    def own_handlers():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    if run is None:
        own_handlers()
    try:
        init(args, handle_signals=run is not None)
    except UsageError as exc:
        print(f'{name}: error: {exc}', file=sys.stderr)
        return exc.exit_code
    node = None
    code = 0
    # the executor exists before the node: a signal while the node starts must not leave a
    # half-made executor (rclpy.spin makes its own), whose __del__ prints a traceback
    executor = make_executor() if events else SingleThreadedExecutor()
    if events:
        own_handlers()                  # the EventsExecutor installs its own (C++) ones
    try:
        node = factory()
        executor.add_node(node)
        if run is None:
            while not stop.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=SIGNAL_POLL_S)
        else:
            run(node, executor)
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
        _after_shutdown(executor.shutdown)
        if node is not None:            # even if the executor met the dead context
            _after_shutdown(node.destroy_node)
        shutdown()
    return code
