"""Battery input that cannot lie alone (issue 10, findings 2 and 7): runtime.battery.

Finding 2: one 100 % reading at the dock with the real battery lower certified charge steps,
and a reading that was never repeated kept certifying them.  Finding 7: a float32
``percentage`` of 0.37 read as level 36, a full 0.95 never counted as full.
"""
import math

import numpy as np
import pytest

from rsr_ros import domains
from rsr_ros.bundle import format as bundles
from rsr_ros.runtime.battery import (BATTERY_TIMEOUT, BatteryGate, CONFIRMATIONS, NOISE_TOL,
                                     READING_TOL)
from rsr_ros.runtime.mission import MissionRuntime

RATE = 4.0          # charge_per_second of the test gate, %/s
#: The real battery of issue 19's probe (percent), and how far ahead its spoofs are stamped.
REAL_PERCENT, FORGED_S = 42.0, 100.0
#: A certified level may exceed the physics by float rounding, nothing more (percent).
CEILING_SLACK = 1e-9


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
    # rates are on the receiver's clock (issue 19): a stamp does not buy time, ahead of the
    # receiver's clock or not
    assert 'ahead of the receiver' in g.offer(40.0 + RATE * 3.0, 1.01, stamp=3.0, docked=True)
    assert "receiver's clock" in g.offer(40.0 + RATE * 3.0, 1.01, stamp=0.9, docked=True)
    assert g.offer(40.0 + RATE * 3.0, 3.0, stamp=0.9, docked=True) is None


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


# -- receiver-side time (issue 19, item 2) ---------------------------------------------------
def test_a_stamp_ahead_of_the_receivers_clock_is_rejected():
    g = gate(stamp_tolerance=0.5)
    assert g.offer(42.0, 10.0, stamp=10.4, docked=True) is None        # within the skew
    reason = g.offer(100.0, 10.5, stamp=110.5, docked=True)
    assert 'ahead of the receiver' in reason and '100.00 s' in reason and g.rejected == 1
    for bad in (math.nan, math.inf, -1.0):
        assert 'is not a time' in g.offer(42.0, 11.0, stamp=bad, docked=True)
    assert g.accepted == 1 and g.last.raw == 42.0


def test_rates_are_measured_on_the_receivers_steady_clock():
    """A robot's ROS time may jump (an NTP step); the steady clock the node passes may not."""
    g = gate()
    assert g.offer(40.0, 1000.0, clock=5.0, docked=True) is None
    # 100 s on the ROS clock, 0.5 s on the steady one: 4 %/s allows 2 %, not 60
    assert 'charge_per_second' in g.offer(100.0, 1100.0, clock=5.5, docked=True)
    assert g.offer(42.0, 1100.0, clock=5.5, docked=True) is None       # 2 % in 0.5 s: yes
    assert g.rejected == 1 and g.last.clock == 5.5


@pytest.mark.parametrize('n', [2, 10, 100])
def test_a_burst_of_n_readings_certifies_no_more_than_physics(n):
    """N readings, each a noise step above the last, within 1 ms of receiver time: each
    is within the noise of its predecessor, but together they are not."""
    g = gate(timeout=60.0)
    assert g.offer(42.0, 0.0, docked=True) is None
    assert g.offer(42.0, 0.5, docked=True) is None
    assert g.certified_level(0.5) == 42
    t = 1.0
    for k in range(1, n + 1):
        t += 1e-3 / n
        assert g.offer(42.0 + k * NOISE_TOL, t, docked=True) is None
    assert g.last.raw == 42.0 + n * NOISE_TOL
    allowed = 42.0 + NOISE_TOL + RATE * (t - 0.5) + CEILING_SLACK    # 44.5 %
    assert g.certified_level(t) <= allowed      # on main: 42 + (n - 1) / 2 (91 for n = 100)
    # stamped a second apart (the sender's claim), received within a millisecond: rejected
    h = gate(timeout=60.0)
    assert h.offer(42.0, 1000.0, stamp=0.0, docked=True) is None
    rejected = [h.offer(min(42.0 + RATE * k, 100.0), 1000.0 + 1e-3 * k / n, stamp=float(k),
                        docked=True) for k in range(1, n + 1)]
    assert all(r and "receiver's clock" in r for r in rejected) and h.accepted == 1


def test_the_ceiling_follows_real_charging_and_a_spike_down_lowers_it_only_when_confirmed():
    g = gate(timeout=60.0, drain_rate=1.0)
    t, real = 0.0, 20.0
    for _ in range(45):                     # the charger's true rate, read every 0.5 s
        assert g.offer(real, t, docked=True) is None
        t, real = t + 0.5, min(100.0, real + RATE * 0.5)
    assert g.certified_level(t) == 100
    g.offer(60.0, t, docked=False)              # undocked at 100 % ... a spike down
    assert g.offer(100.0, t + 0.5, docked=False) is None       # back: it was a spike
    assert g.last.ceiling == pytest.approx(100.0 + NOISE_TOL)
    g.offer(30.0, t + 1.0, docked=False)        # a real fall, confirmed by the next one
    assert g.offer(30.0, t + 1.5, docked=False) is None
    assert g.last.ceiling == pytest.approx(30.0 + NOISE_TOL)


def packaged(name: str = 'service_robot') -> MissionRuntime:
    domain = domains.get(name)
    return MissionRuntime(bundles.load(bundles.default_path(domain.name)), domain,
                          belief_timeout=0.0)


def test_forged_stamps_certify_no_charge_beyond_physics_at_the_runtime():
    """Issue 19, probe 2: two spoofed 100 % readings stamped 100 s ahead while the real
    battery reads 42 %.  On main 6 charge steps were certified (40 → 88) and the robot
    was sent to R8_look; the receiver saw 0.5 s of charging, not 100 s."""
    rt = packaged()
    t = to_charge_need(rt)
    real = REAL_PERCENT
    ups = [rt.on_battery(real, now=t, stamp=t), rt.on_battery(real, now=t + 0.5, stamp=t + 0.5)]
    before = rt.state['battery_level']
    assert before <= real
    spoofs = [rt.on_battery(100.0, now=t + 1.0 + 0.1 * k, stamp=t + FORGED_S + 0.1 * k)
              for k in range(2)]
    assert all('ahead of the receiver' in u.rejected for u in spoofs)
    # unstamped, the same spoofs rise faster than the charger allows on the receiver's clock
    spoofs += [rt.on_battery(100.0, now=t + 1.3 + 0.1 * k) for k in range(2)]
    assert all('charge_per_second' in u.rejected for u in spoofs[2:])
    later = [rt.on_battery(real, now=t + 2.0 + 0.5 * k, stamp=t + 2.0 + 0.5 * k)
             for k in range(60)]
    assert charges(spoofs + later, rt) == 0
    assert rt.state['battery_level'] == before <= real
    assert rt.goal.node == rt.domain.dock and rt.need[0] == 'battery'
    assert rt.counts['rejected_readings'] == 4
    assert charges(ups, rt) >= 1       # what the real readings do certify, they certify


@pytest.mark.parametrize('n', [2, 20, 100])
def test_a_burst_of_n_readings_certifies_no_charge_beyond_physics_at_the_runtime(n):
    rt = packaged()
    t = to_charge_need(rt)
    ups = [rt.on_battery(REAL_PERCENT, now=t), rt.on_battery(REAL_PERCENT, now=t + 0.5)]
    before = rt.state['battery_level']
    burst = [rt.on_battery(REAL_PERCENT + k * NOISE_TOL, now=t + 0.5 + 1e-3 * k / n)
             for k in range(1, n + 1)]
    assert all(u.rejected is None for u in burst) and charges(ups, rt) >= 1
    assert charges(burst, rt) == 0 and rt.state['battery_level'] == before
    assert rt.goal.node == rt.domain.dock
