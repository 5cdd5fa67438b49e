"""The player's timing: which message of a log goes out when (``ros2 bag play``'s options),
streamed from the reader.  No rclpy here: player_node publishes."""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import math

from rsr_ros.errors import UsageError
from rsr_ros.logs.reader import open_log

#: rosbag2's default --clock frequency (Hz).
DEFAULT_CLOCK_HZ = 40.0
#: How long playback waits for every topic to have a matched subscriber, seconds.
DEFAULT_WAIT_S = 5.0


@dataclass
class PlayItem:
    """One message to re-publish: when (s after the first), topic, type, QoS, CDR bytes."""

    delay: float
    topic: str
    type_name: str
    qos: list
    data: bytes
    log_time_ns: int = 0


def add_play_args(parser: argparse.ArgumentParser) -> None:
    """The playback options of ``player_node`` and ``rsr replay --publish`` (ros2 bag play's)."""
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor (default %(default)s)')
    parser.add_argument('--loop', action='store_true', help='play again from the start, '
                        'until interrupted')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='play only these topics (default: all)')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='start S seconds after the first message')
    parser.add_argument('--delay', type=float, default=0.0, metavar='S',
                        help='sleep S seconds before playing (after the subscriber wait)')
    parser.add_argument('--clock', type=float, nargs='?', const=DEFAULT_CLOCK_HZ, default=None,
                        metavar='HZ', help='publish /clock at HZ (default '
                        f'{DEFAULT_CLOCK_HZ:g}) with the log time; the recorded /clock is '
                        'not played')
    parser.add_argument('--wait-for-subscribers', type=float, default=DEFAULT_WAIT_S,
                        metavar='S', help='wait up to S s until every topic has a matched '
                        'subscriber before publishing (default %(default)s; 0: no wait)')


def check_play_args(args) -> None:
    """Reject playback options that make no sense (UsageError names the option)."""
    def finite(name, value, low, strict):
        if not (math.isfinite(value) and (value > low if strict else value >= low)):
            raise UsageError(f'--{name} must be a finite number {">" if strict else ">="} '
                             f'{low:g}, got {value!r}')
    finite('rate', args.rate, 0.0, True)
    finite('start-offset', args.start_offset, 0.0, False)
    finite('delay', args.delay, 0.0, False)
    finite('wait-for-subscribers', args.wait_for_subscribers, 0.0, False)
    if args.clock is not None:
        finite('clock', args.clock, 0.0, True)


def iter_schedule(log, rate: float = 1.0, topics=None, start_offset: float = 0.0,
                  qos: dict | None = None):
    """The messages of ``log`` with their re-publishing delays, streamed (bounded memory).

    Delay = (log time - first log time - ``start_offset``) / ``rate``; earlier messages are
    skipped.  ``qos``: {topic: offered profiles} (default: :meth:`McapLog.topics`).
    """
    if not (rate > 0 and math.isfinite(rate)):
        raise UsageError(f'--rate must be a finite number > 0, got {rate!r}')
    qos = {t: q for t, (_, q) in log.topics().items()} if qos is None else qos
    t0 = None
    for m in log.messages(topics):
        t0 = m.log_time_ns if t0 is None else t0
        offset = (m.log_time_ns - t0) * 1e-9 - start_offset
        if offset < 0:
            continue
        yield PlayItem(offset / rate, m.topic, m.schema, qos.get(m.topic, []), m.data,
                       m.log_time_ns)


def play_schedule(path: str, rate: float = 1.0, topics=None) -> tuple[list, object]:
    """The messages of a log with their re-publishing delays (log time / rate), and the log
    (``recovered``/``problem`` say whether it was cut).  No rclpy here: the node publishes."""
    log = open_log(path)
    return list(iter_schedule(log, rate, topics)), log
