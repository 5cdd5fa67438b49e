"""switcher_node's inputs under lock-step: every reading, in the simulator's order.

The node's callbacks only buffer (:class:`~rsr_ros.runtime.input_order.InputOrder`); the
inputs are handled as the order releases them, with the runtime's clock at each input's
own stamp (its simulated time, whatever the load), and the runtime's tick every
``tick_period`` simulated seconds of that clock.  The switcher acknowledges on
``/lock_step`` (:class:`~rsr_ros.nodes.lock_step.Follower`) after each mark it holds at,
after each belief, right after any input that made a decision (sim_node checks that it held
there), and every ACK_EVERY_S of simulated time (sim_node's window).  Each acknowledgement
carries the goal (sim_node drives to it) and the runtime's horizon.  Decisions that are
free steps of the horizon last acknowledged (``Horizon.free``: a charge that neither
switches nor changes the goal) are taken where sim_node need not hold: they are neither
acknowledged at once nor reported as ``decided``.
"""
from __future__ import annotations

from dataclasses import replace
import math

from rsr_ros.nodes.lock_step import Follower, SWITCHER
from rsr_ros.runtime import handshake, wire
from rsr_ros.runtime.horizon import PoseSource
from rsr_ros.runtime.input_order import InputOrder

#: Simulated seconds of handled input between two progress acknowledgements (well inside
#: lock_step.WINDOW_S).
ACK_EVERY_S = 1.0


def _event_stamp(kind: str, text: str) -> int | None:
    """The stamp (ns) of an observation or navigation event, None when it has none."""
    try:
        if kind == 'observation':
            stamp = wire.parse_stamped_observation(text).stamp
        else:
            stamp = wire.parse_navigation_status(text)['stamp']
    except wire.WireError:
        return None
    return None if stamp is None or not math.isfinite(stamp) else wire.seconds_ns(stamp)


class OrderedInputs:
    """Lock-step inputs of switcher ``node``: ``handlers`` {kind: callback(msg)} for pose,
    battery, observation, navigation and belief; ``tick()`` every ``tick_period`` s."""

    def __init__(self, node, handlers: dict, tick, tick_period: float, pose: PoseSource):
        self._node, self._handlers, self._tick = node, handlers, tick
        self._period, self._next_tick = float(tick_period), float(tick_period)
        self.pose = pose
        self._order = InputOrder()
        self._follower = Follower(node, SWITCHER, self._on_lock_step)
        self._stamp = 0                 # ns of the input being handled
        self._acked_ns = 0
        self.decided = 0                # 1 + the stamp (ns) of the last deciding input
        self.free = 0                   # decisions taken as free steps (not held)
        self._horizon = None            # the horizon last acknowledged
        self._goals = 0                 # goals sent before the input being handled
        self.navigation = 0             # navigation events handled
        self._pumping = False
        self.paused = lambda: False     # the switcher's: handle nothing while it says so

    def now(self) -> float:
        """The simulated time of the inputs handled so far (s)."""
        return self._order.now_ns * 1e-9

    # -- arrivals ----------------------------------------------------------------------------
    def offer(self, kind: str, msg) -> None:
        """A pose, battery, observation or navigation message arrived."""
        stamp = wire.stamp_ns(msg) if kind in ('pose', 'battery') else \
            _event_stamp(kind, msg.data)
        if self._order.add(kind, stamp, msg):
            self.pump()

    def offer_belief(self, msg) -> None:
        try:
            seq = wire.belief_seq(msg)
        except wire.WireError:
            seq = None                  # the handler warns about it
        if self._order.add_belief(seq, msg):
            self.pump()

    def _on_lock_step(self, rec: dict) -> None:
        if rec['node'] == handshake.SIMULATOR:
            self._order.add_mark(rec)
        else:
            self._order.published(rec['mark'], rec['belief'])
            if rec['horizon'] is not None:
                self._order.schedule(*(rec['horizon'].republish or (None, None)))
        self.pump()

    # -- release -----------------------------------------------------------------------------
    def pump(self) -> None:
        """Handle everything the order releases now."""
        if self._pumping:
            return
        self._pumping = True
        try:
            while not self.paused() and (item := self._order.pop()) is not None:
                if item[0] == 'input':
                    _, kind, self._stamp, msg = item
                    self.navigation += kind == 'navigation'
                    self._goals = self._node._output.goals
                    self._handlers[kind](msg)
                    self._ticks()
                    if self._order.now_ns - self._acked_ns >= ACK_EVERY_S * 1e9:
                        self.ack()
                elif item[0] == 'belief':
                    self._stamp = self._order.now_ns
                    self._handlers['belief'](item[2])
                    self.ack()
                elif item[1]['hold']:
                    self.ack()
        finally:
            self._pumping = False

    def _ticks(self) -> None:
        now = self.now()
        if now + 1e-9 >= self._next_tick:
            self._next_tick = (math.floor(now / self._period + 1e-9) + 1) * self._period
            self._tick()

    def handled(self, decisions) -> None:
        """An input was handled; one that made ``decisions`` is acknowledged at once, unless
        they are all free steps of the horizon last acknowledged and sent no goal."""
        if not decisions:
            return
        if self._horizon is not None and self._horizon.frees(decisions) and \
                self._node._output.goals == self._goals:
            self.free += len(decisions)
            return
        self.decided = self._stamp + 1
        self.ack()

    def ack(self) -> None:
        """What the switcher has consumed, its goal and its horizon, on /lock_step."""
        node = self._node
        counts = dict(node._consumed.ack(), mark=self._order.at_mark,
                      navigation=self.navigation, decisions=node._seq, decided=self.decided,
                      free=self.free)
        goal = node._goal_msg
        goal = None if goal is None else (goal.pose.position.x, goal.pose.position.y,
                                          node._output.goals)
        self._acked_ns = self._order.now_ns
        self._horizon = replace(node.runtime.horizon(), pose=self.pose)
        self._follower.ack(counts, goal, self._horizon)
