"""Core belief filter: Bayes updates, habit prior, tracking a change, wire formats, errors."""
from types import SimpleNamespace

import numpy as np
import pytest

from rsr_ros.errors import ConfigError
from rsr_ros.runtime import belief, wire
from rsr_ros.runtime.belief import BeliefError, BeliefFilter, InconsistentObservation

ROOMS = ('R1', 'R4', 'R8')
#: Floating-point agreement of hand-computed and filtered probabilities.
TOL = 1e-12
#: Documented in docs/belief.md for the default λ: 90 % of seeds track within this many rounds.
TRACKED_Q90_ROUNDS = 35
TRACKED_MEDIAN_ROUNDS = 20


def test_seen_update_matches_hand_computed_bayes():
    f = BeliefFilter(ROOMS, p_detect=0.9, p_false_alarm=0.1, initial=[3.0, 1.0, 0.0],
                     pseudo_count=0.5)
    prior = np.array([3.5, 1.5, 0.5]) / 5.5
    np.testing.assert_allclose(f.p, prior, atol=TOL)
    post = f.observe('R4', True)
    # P(j | seen in R4) ∝ P(seen in R4 | j) P(j): 0.1, 0.9, 0.1 for j = R1, R4, R8.
    unnorm = np.array([0.1 * 3.5, 0.9 * 1.5, 0.1 * 0.5]) / 5.5
    np.testing.assert_allclose(post, unnorm / unnorm.sum(), atol=TOL)
    np.testing.assert_allclose(f.posterior, post, atol=TOL)
    np.testing.assert_allclose(f.p, prior, atol=TOL)  # within a round p does not change


def test_sequence_of_not_seen_updates_matches_hand_computed_bayes():
    f = BeliefFilter(ROOMS, p_detect=0.95, p_false_alarm=0.02)
    f.observe('R1', False)
    f.observe('R8', False)
    f.observe('R1', False)
    # Uniform prior; L(not seen in R1) = [0.05, 0.98, 0.98], L(not seen in R8) = [.98, .98, .05]
    unnorm = np.array([0.05 * 0.98 * 0.05, 0.98 * 0.98 * 0.98, 0.98 * 0.05 * 0.98])
    np.testing.assert_allclose(f.posterior, unnorm / unnorm.sum(), atol=TOL)
    assert f.looks == 3
    np.testing.assert_allclose(f.likelihood('R8', False), [0.98, 0.98, 0.05], atol=TOL)


def test_end_round_forgets_and_counts_the_find():
    f = BeliefFilter(ROOMS, forgetting=0.5, pseudo_count=0.2, initial=[2.0, 0.0, 4.0])
    f.observe('R1', False)
    p = f.end_round('R4')
    counts = np.array([1.0, 1.0, 2.0])  # 0.5·[2, 0, 4] + onehot(R4)
    np.testing.assert_allclose(f.counts, counts, atol=TOL)
    np.testing.assert_allclose(p, (counts + 0.2) / (counts + 0.2).sum(), atol=TOL)
    np.testing.assert_allclose(f.posterior, p, atol=TOL)  # the next round starts from p
    assert f.rounds == 1 and f.looks == 0
    f.reset()
    np.testing.assert_allclose(f.counts, [2.0, 0.0, 4.0], atol=TOL)
    assert f.rounds == 0


def test_pseudo_count_keeps_every_probability_positive():
    f = BeliefFilter(ROOMS, forgetting=0.9, pseudo_count=0.1)
    bound = f.min_probability()
    for _ in range(2000):  # the human is always found in R1
        f.end_round('R1')
    assert f.p[1] > 0 and f.p[2] > 0
    assert f.p.min() >= bound - TOL
    # Steady state: counts → 1/(1−λ) = 10 in R1, so p_R4 → 0.1 / 10.3.
    np.testing.assert_allclose(f.p[1], 0.1 / 10.3, rtol=1e-6)
    # Even then a human in R8 is found: looking and not seeing elsewhere moves the posterior.
    for _ in range(3):
        f.observe('R1', False)
        f.observe('R4', False)
    assert int(np.argmax(f.posterior)) == 2


def test_default_forgetting_tracks_a_change_within_documented_rounds():
    result = belief.tracking_experiment(seeds=range(200))
    rounds = result['rounds_to_track']
    assert rounds['not_reached'] == 0
    assert rounds['median'] <= TRACKED_MEDIAN_ROUNDS
    assert rounds['q90'] <= TRACKED_Q90_ROUNDS
    # Before the change p is close to the truth as well (it can track at all).
    assert result['steady_tv_before']['mean'] < 2 * belief.TRACKING_TOLERANCE


def test_forgetting_trades_tracking_speed_for_noise():
    fast = belief.tracking_experiment(seeds=range(60), forgetting=0.7)
    slow = belief.tracking_experiment(seeds=range(60), forgetting=0.97)
    never = belief.tracking_experiment(seeds=range(20), forgetting=1.0, change_round=100,
                                       rounds_after=40)
    assert fast['rounds_to_track']['median'] < slow['rounds_to_track']['median']
    assert fast['steady_tv_after']['mean'] > slow['steady_tv_after']['mean']
    # Without forgetting 100 rounds of history outweigh 40 new ones: no tracking.
    assert never['rounds_to_track']['not_reached'] == 20


def test_tracking_experiment_is_reproducible():
    a = belief.tracking_experiment(seeds=range(5), change_round=10, rounds_after=20)
    b = belief.tracking_experiment(seeds=range(5), change_round=10, rounds_after=20)
    assert a == b


@pytest.mark.parametrize('kwargs, name', [
    ({'p_detect': 0.0}, 'p_detect'),
    ({'p_detect': 1.1}, 'p_detect'),
    ({'p_detect': float('nan')}, 'p_detect'),
    ({'p_false_alarm': -0.1}, 'p_false_alarm'),
    ({'p_detect': 0.5, 'p_false_alarm': 0.5}, 'p_false_alarm'),
    ({'forgetting': 0.0}, 'forgetting'),
    ({'forgetting': 1.5}, 'forgetting'),
    ({'pseudo_count': 0.0}, 'pseudo_count'),
    ({'pseudo_count': True}, 'pseudo_count'),
    ({'initial': [1.0, -1.0, 0.0]}, 'initial'),
    ({'initial': [1.0, 1.0]}, 'initial'),
])
def test_bad_parameters_name_the_parameter(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        BeliefFilter(ROOMS, **kwargs)


@pytest.mark.parametrize('labels, text', [
    ([], 'at least one'), (['R1', 'R1'], 'twice'), (['R1', 'R|4'], 'reserved'),
    (['R1', 'R:4'], 'reserved'), (['R 1'], 'reserved'), (['R1', ''], 'non-empty'),
    ('R1', 'list'),
])
def test_bad_rooms_are_rejected(labels, text):
    with pytest.raises(ConfigError, match=text):
        BeliefFilter(labels)


def test_unknown_room_is_named():
    f = BeliefFilter(ROOMS)
    for call in (lambda: f.observe('R9', True), lambda: f.end_round('R9'),
                 lambda: f.likelihood('R9', False)):
        with pytest.raises(BeliefError, match="'R9'"):
            call()
    np.testing.assert_allclose(f.posterior, np.full(3, 1 / 3), atol=TOL)


def test_impossible_observation_is_rejected_and_leaves_state_unchanged():
    f = BeliefFilter(ROOMS, p_detect=1.0, p_false_alarm=0.0)
    f.observe('R1', False)
    f.observe('R4', False)
    before = f.posterior
    np.testing.assert_allclose(before, [0, 0, 1], atol=TOL)
    with pytest.raises(InconsistentObservation, match='R8:not_seen'):
        f.observe('R8', False)
    np.testing.assert_allclose(f.posterior, before, atol=TOL)


def test_set_models_keep_state():
    f = BeliefFilter(ROOMS)
    f.end_round('R8')
    f.observe('R1', False)
    counts, post = f.counts, f.posterior
    f.set_sensor_model(0.8, 0.1)
    f.set_habit_model(0.5, 1.0)
    np.testing.assert_allclose(f.counts, counts, atol=TOL)
    np.testing.assert_allclose(f.posterior, post, atol=TOL)
    np.testing.assert_allclose(f.p, (counts + 1.0) / (counts + 1.0).sum(), atol=TOL)
    np.testing.assert_allclose(f.likelihood('R1', True), [0.8, 0.1, 0.1], atol=TOL)


def test_observation_format_round_trips():
    for room in ROOMS:
        for seen in (True, False):
            assert wire.parse_observation(wire.format_observation(room, seen)) == (room, seen)
    assert wire.format_observation('R4', False) == 'R4:not_seen'
    assert wire.parse_observation(' R4:seen\n') == ('R4', True)


@pytest.mark.parametrize('text', ['', 'R4', 'R4:', ':seen', 'R4:Seen', 'R4:seen:x', 'R4 seen',
                                  '{"room": "R4"}', None, 5])
def test_malformed_observations_raise(text):
    with pytest.raises(wire.WireError):
        wire.parse_observation(text)


def _msg(label, size, stride, data, offset=0):
    dim = SimpleNamespace(label=label, size=size, stride=stride)
    return SimpleNamespace(layout=SimpleNamespace(dim=[dim], data_offset=offset), data=data)


def test_layout_round_trips_and_decodes():
    assert wire.encode_layout(ROOMS) == 'R1|R4|R8'
    assert wire.decode_layout('R1|R4|R8', 3) == ROOMS
    assert wire.decode_belief(_msg('R1|R4|R8', 3, 3, [0.5, 0.25, 0.25])) == {
        'R1': 0.5, 'R4': 0.25, 'R8': 0.25}


@pytest.mark.parametrize('msg, text', [
    (_msg('R1|R4', 3, 3, [0.5, 0.25, 0.25]), 'size'),
    (_msg('R1|R4|R8', 3, 1, [0.5, 0.25, 0.25]), 'stride'),
    (_msg('R1|R4|R8', 3, 3, [0.5, 0.25, 0.25], offset=1), 'data_offset'),
    (_msg('R1|R4|R8', 3, 3, [0.5, 0.5]), '2 values'),
    (_msg('R1|R4|R8', 3, 3, [0.5, 0.5, 0.5]), 'probability'),
    (_msg('R1|R1|R8', 3, 3, [0.5, 0.25, 0.25]), 'twice'),
    (_msg('R1||R8', 3, 3, [0.5, 0.25, 0.25]), 'non-empty'),
])
def test_bad_belief_messages_raise(msg, text):
    with pytest.raises(wire.WireError, match=text):
        wire.decode_belief(msg)


def test_benchmark_quick_runs():
    from rsr_ros.apps.benchmarks import belief as bench
    result = bench.run(quick=True)
    assert result['calls'] == 2000
    assert result['observe_us']['median'] > 0
