"""The closed loop: in-process engine (determinism, battery, policies) and the ROS launcher."""
from pathlib import Path

from mcap_ros2.reader import read_ros2_messages
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from rsr_ros.apps.benchmarks import lock_step as lock_step_bench
from rsr_ros.apps.loop import engine as eng
from rsr_ros.apps.loop.rounds import completed
from rsr_ros.apps.plots import report
from rsr_ros.errors import UsageError


@pytest.fixture(scope='module')
def five_rounds():
    return eng.Engine('switching', seed=3, rounds=5).run()


def test_same_seed_identical_record_sequence():
    a = eng.Engine('switching', seed=7, rounds=2).run()
    b = eng.Engine('switching', seed=7, rounds=2).run()
    assert len(a.inputs) > 1000 and len(a.decisions) > 20
    assert a.inputs == b.inputs
    assert a.decisions == b.decisions
    assert a.humans == b.humans
    c = eng.Engine('switching', seed=8, rounds=1).run()     # another seed: from round 0 on
    assert c.inputs != a.inputs[:len(c.inputs)]


def test_battery_never_empties_over_five_rounds(five_rounds):
    r = five_rounds
    assert len(completed(r.rounds)) == 5
    levels = [i[2] for i in r.inputs if i[0] == 'battery']
    assert min(levels) > 0.0
    assert r.violations.total == 0, r.violations.details
    # the loop really drove: every round found the human in its true room
    for rnd in completed(r.rounds):
        assert rnd.found_room == rnd.human
        assert rnd.time_to_find == pytest.approx(rnd.predicted, rel=0.25, abs=10.0)


def test_rounds_follow_theorem_one(five_rounds):
    rounds = completed(five_rounds.rounds)
    with_bounds = [r for r in rounds if r.bounds is not None]
    assert with_bounds, 'no round played inside its own polytope'
    dom = eng.Engine('switching').domain
    for r in with_bounds:
        lo, hi = r.bounds
        assert lo - 1e-6 <= dom.optimum(r.p) <= hi + 1e-6
        assert hi == pytest.approx(r.expected)
    assert all(r.switched == (r.active != prev.active)
               for prev, r in zip(rounds, rounds[1:]))


def test_policies_meet_the_same_humans(demo_policies):
    """Every policy on the demo's game, one seed, two rounds (conftest's demo_policies)."""
    _, out = demo_policies
    assert set(out) == set(eng.POLICIES)
    humans = {tuple(r.humans[:2]) for r in out.values()}
    assert len(humans) == 1
    assert all(r.violations.total == 0 for r in out.values())
    assert all(len(r.times_to_find) == 2 for r in out.values())
    fixed = out['fixed']
    assert len(set(fixed.strategies)) == 1      # one strategy all run long
    assert np.isfinite(out['resynth'].mean_time_to_find)


def test_bad_policy_is_a_usage_error():
    with pytest.raises(UsageError, match='policy'):
        eng.Engine('greedy')


#: The equality test's seed: its human is in R4, the first room searched, and the first look
#: finds it: a sighting, a new belief, a return, charging and a miss within UNTIL_S.
EQUALITY_SEED, UNTIL_S = 7, 80.0
#: Rounds the runs complete before UNTIL_S (the sighting's; the next round's looks miss).
UNTIL_ROUNDS = 1


@pytest.fixture(scope='module')
def lock_step_runs(tmp_path_factory):
    """Four processes (lock_step_bench.loop: the demo's robust game) on EQUALITY_SEED until
    UNTIL_S simulated seconds, in the horizon lock-step and in the per-step one (a hold at
    every output); the launcher fails unless every process exits 0."""
    tmp = tmp_path_factory.mktemp('lock_step')
    return {mode: lock_step_bench.loop(str(tmp / mode), 3, mode, until=UNTIL_S,
                                       seed=EQUALITY_SEED) for mode in ('horizon', 'step')}


def test_ros_multi_process_loop(lock_step_runs):
    """The horizon run of the four processes: an MCAP every reader decodes, replay exact,
    no violation (the launcher's clean exits: lock_step_runs; its rounds: test_library_ros)."""
    path = lock_step_runs['horizon']['mcap']
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        n = sum(1 for c, _, raw in r.messages() if r.deserialize(raw, c.msgtype) is not None)
    assert n > 100
    assert sum(1 for m in read_ros2_messages(path) if m.ros_msg is not None) == n
    summary = report.analyse(path, optimum=False)
    assert summary['replay']['ok'], summary['replay']['divergence']
    assert summary['rounds'] == UNTIL_ROUNDS and summary['violations']['total'] == 0


def test_horizon_lock_step_decides_as_the_per_step_one(lock_step_runs):
    """The same seed in the horizon lock-step and in the per-step one (a hold at every
    output): every /decision record equal field by field (time, consumed belief numbers
    and all), read with an independent MCAP reader; no decision where sim_node did not
    hold; the horizon mode held at a fraction of the outputs."""
    runs = lock_step_runs
    records = {mode: lock_step_bench.decision_records(r['mcap']) for mode, r in runs.items()}
    cmp = lock_step_bench.compare(records['horizon'], records['step'], until=UNTIL_S - 5.0)
    assert cmp['identical'], cmp['first_differences']
    assert cmp['compared'] > 15 and {'consumed', 'time', 'wait', 'p'} <= set(cmp['fields'])
    assert any(r['input_name'] == 'here' for r in records['horizon'])       # the sighting
    held = {mode: r['lock_step'] for mode, r in runs.items()}
    assert all(h is not None and h['decisions_outside_holds'] == 0 for h in held.values())
    assert held['horizon']['holds'] * 10 < held['step']['holds'], held
    assert held['horizon']['free_charge_steps'] > 3, held      # charges held at their end
