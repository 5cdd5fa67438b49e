"""Battery input that cannot lie alone (issue 10, findings 2 and 7): runtime.battery.

Finding 2: one 100 % reading at the dock with the real battery lower certified charge steps,
and a reading that was never repeated kept certifying them.  Finding 7: a float32
``percentage`` of 0.37 read as level 36, a full 0.95 never counted as full.
"""
import numpy as np
import pytest

from rsr_ros.runtime.battery import (BATTERY_TIMEOUT, BatteryGate, CONFIRMATIONS, NOISE_TOL,
                                     READING_TOL)
from rsr_ros.runtime.mission import MissionRuntime

RATE = 4.0          # charge_per_second of the test gate, %/s


def gate(**kw) -> BatteryGate:
    return BatteryGate(100.0, RATE, lambda p: int(np.floor(p)), **kw)


def f32(fraction: float) -> float:
    """What a ``BatteryState.percentage`` of ``fraction`` reads as, in percent."""
    return 100.0 * float(np.float32(fraction))


def test_a_rise_while_not_docked_is_rejected_a_fall_is_accepted():
    g = gate()
    assert g.offer(50.0, 0.0) is None
    reason = g.offer(60.0, 100.0)
    assert 'while not docked' in reason and g.rejected == 1
    assert g.offer(50.0 + NOISE_TOL, 100.1) is None              # sensor noise
    assert g.offer(10.0, 100.2) is None and g.last.raw == 10.0   # lower is always safe


def test_a_rise_faster_than_charge_per_second_is_rejected_with_the_rate():
    g = gate()
    assert g.offer(40.0, 0.0, docked=True) is None
    reason = g.offer(100.0, 0.5, docked=True)
    assert 'charge_per_second 4 %/s' in reason and '0.50 s' in reason
    assert g.offer(40.0 + RATE * 1.0, 1.0, docked=True) is None  # exactly the physics
    # the reading's own stamp is the battery's clock: a burst keeps its true spacing
    assert g.offer(40.0 + RATE * 3.0, 1.01, stamp=3.0, docked=True) is None


def test_charge_is_certified_only_by_consistent_docked_readings():
    g = gate(timeout=60.0)
    assert g.offer(42.0, 0.0, docked=True) is None
    assert g.certified_level(0.0) is None                        # one reading is alone
    assert g.offer(100.0, 20.0, docked=True) is None             # physically possible...
    assert g.certified_level(20.0) == 42                         # ...but not confirmed
    assert g.offer(100.0, 20.5, docked=True) is None
    assert g.certified_level(20.5) == 100
    assert g.offer(99.0, 21.0, docked=False) is None             # left the dock
    assert g.offer(99.0, 21.5, docked=True) is None
    assert g.certified_level(21.5) is None                       # the run was broken
    assert CONFIRMATIONS == 2


def test_readings_expire():
    g = gate(timeout=2.0)
    g.offer(80.0, 0.0, docked=True)
    g.offer(80.0, 0.5, docked=True)
    assert g.certified_level(2.0) == 80
    assert g.certified_level(2.1) is None and g.measured_level(2.5) == 80   # one left
    assert g.measured(2.6) is None
    assert g.status(2.6)[0] == 'WARN' and 'battery_timeout' in g.status(2.6)[1]
    assert g.stale_for(3.0) == pytest.approx(0.5)        # expired at 0.5 + 2 s


def test_float32_readings_keep_their_level_and_full_reading_counts_as_full():
    g = gate()
    lows = [k for k in range(101) if int(np.floor(f32(k / 100))) != k]
    assert lows, 'float32 rounds some whole percentages down (the finding)'
    assert all(g.level(f32(k / 100)) == k for k in range(101))
    assert all(g.level(k - 10 * READING_TOL) == k - 1 for k in range(1, 101))
    full = gate(full_reading=95.0)
    assert f32(0.95) < 95.0
    assert full.normalise(f32(0.95)) == 100.0 and full.level(full.normalise(f32(0.95))) == 100
    assert full.normalise(94.0) == 94.0


# -- the same at the mission runtime (what failed on main) ---------------------------------
def to_charge_need(rt, *, readings=True, found_first=False) -> float:
    """Drive the runtime until it waits to charge; returns the clock.  With ``readings``
    the real battery reads the game's level before each arrival (every second, as from a
    robot); ``found_first``: the human is in the first room looked into."""
    t = 0.0
    rt.on_belief(rt.bundle.P[0], stamp=t)
    for _ in range(200):
        kind, arg = rt.need
        t += 1.0
        if kind == 'battery':
            return t
        if kind == 'arrival':
            if readings:
                rt.on_battery(float(rt.states.level[rt.g]) * rt.domain.battery.resolution, now=t)
            rt.on_pose(*rt.fp.positions[arg], now=t)
        elif kind == 'observation':
            rt.on_observation(arg, found_first, now=t)
        else:
            raise AssertionError(rt.waiting)
    raise AssertionError('no charge need')


def charges(updates, rt) -> int:
    return sum(d.a == rt.game.output_names.index('charge') for u in updates for d in u.decisions)


def test_a_single_spoofed_full_reading_certifies_no_charge(loaded):
    rt = MissionRuntime(*loaded, belief_timeout=0.0)
    t = to_charge_need(rt)
    real = float(rt.states.level[rt.g]) * rt.domain.battery.resolution
    ups = [rt.on_battery(real, now=t), rt.on_battery(100.0, now=t + 0.1)]
    assert ups[1].rejected and 'charge_per_second' in ups[1].rejected
    ups.append(rt.on_battery(100.0, now=t + 30.0))       # physically possible, but alone
    assert ups[2].rejected is None
    assert charges(ups, rt) == 0 and rt.need[0] == 'battery'
    assert rt.counts['rejected_readings'] == 1
    ups.append(rt.on_battery(real, now=t + 30.5))        # the real battery again
    assert charges(ups, rt) == 0


def test_a_stalled_battery_driver_certifies_no_charge(loaded):
    rt = MissionRuntime(*loaded, belief_timeout=0.0)
    assert rt.on_battery(100.0, now=0.0).rejected is None    # the driver's only reading
    t = to_charge_need(rt, readings=False)
    ups = [rt.on_pose(*rt.fp.positions[rt.domain.dock], now=t + k) for k in range(1, 300)]
    ups += [rt.tick(t + 300.0 + k) for k in range(30)]
    assert charges(ups, rt) == 0 and rt.need[0] == 'battery'
    warnings = [u.warning for u in ups if u.warning]
    assert len(warnings) == 1 and 'battery reading expired' in warnings[0]
    assert rt.diagnostics()[0][1] == 'WARN'
    assert BATTERY_TIMEOUT < 300


def test_full_reading_lets_a_battery_that_never_reports_100_restart_the_round(loaded):
    rt = MissionRuntime(*loaded, belief_timeout=0.0, full_reading=95.0)
    t = to_charge_need(rt, found_first=True)          # found: back at the dock to charge
    assert rt.states.phase[rt.g] == 'RETURN'
    real, ups = float(rt.states.level[rt.g]), []
    while rt.g != rt.domain.round_start and len(ups) < 400:   # charging at 4 %/s
        t, real = t + 0.5, min(100.0, real + RATE * 0.5)
        ups.append(rt.on_battery(f32(min(real, 95.0) / 100), now=t))   # never above 95 %
    assert all(u.rejected is None for u in ups)
    assert rt.g == rt.domain.round_start, rt.waiting
