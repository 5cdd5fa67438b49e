"""The λ study (issue 17, item 5; rsr_ros/apps/experiments/belief_lag.py): its beliefs are the
closed loop's, its lags and gaps are what they say (no synthesis here: a linear stand-in)."""
import numpy as np
import pytest

from rsr_ros import domains
from rsr_ros.apps.experiments import belief_lag as lag
from rsr_ros.apps.loop import engine as eng

LABELS = ('R1', 'R4', 'R8')


def test_beliefs_are_the_filters_at_each_round_start():
    dom = domains.get(eng.DEMO_DOMAIN)
    humans = ['R1', 'R1', 'R8', 'R4']
    ps = lag.beliefs(dom, humans, 0.5)
    filt = eng.make_filter(dom)
    filt.set_habit_model(0.5, filt.pseudo_count)
    for p, room in zip(ps, humans):
        assert p == pytest.approx(filt.p)
        filt.end_round(room)
    assert ps[0] == pytest.approx([1 / 3] * 3)
    # forgetting matters: λ = 1 remembers both R1 finds more than λ = 0.5 does
    assert lag.beliefs(dom, humans, 1.0)[3][0] > ps[3][0]


def test_lags_count_rounds_from_each_change_until_close():
    a, b = [0.7, 0.1, 0.2], [0.1, 0.7, 0.2]
    truths = [a, a, b, b, b, a, a]
    ps = [a, a, a, [0.15, 0.65, 0.2], b, b, b]
    # change at 2: TV < 0.1 first at round 3 (1 round); change at 5: never within 0.1
    assert lag.lags(ps, truths) == [1, None]
    assert lag.total_variation(a, b) == pytest.approx(0.6)


def test_changepoint_without_hazard_is_plain_counting():
    humans = ['R1', 'R4', 'R1', 'R8', 'R1']
    alpha = 0.5
    ps = lag.changepoint_beliefs(LABELS, humans, hazard=0.0, alpha=alpha)
    counts = np.zeros(3)
    for p, room in zip(ps, humans):
        assert p == pytest.approx((counts + alpha) / (counts.sum() + 3 * alpha))
        counts[LABELS.index(room)] += 1
    # with a hazard, a run of R8 after R1s moves the belief to R8 faster than counting
    switch = ['R1'] * 8 + ['R8'] * 3
    slow = lag.changepoint_beliefs(LABELS, switch, 0.0, 1.0)[-1]
    fast = lag.changepoint_beliefs(LABELS, switch, 0.2, 1.0)[-1]
    assert fast[2] > slow[2] + 0.1


class Linear:
    """A stand-in domain of fixed cost rows: ρ_p is the row best at p, C*(q) the best at q."""

    def __init__(self, rows):
        self.rows, self.syntheses = np.asarray(rows, float), 0

    def synthesize(self, p):
        self.syntheses += 1
        return int(np.argmin(self.rows @ np.asarray(p, float)))

    def costs(self, k):
        return self.rows[k]

    def optimum(self, q):
        return float(np.min(self.rows @ np.asarray(q, float)))


def test_gaps_are_relative_to_the_optimum_at_the_true_p(tmp_path):
    dom = Linear([[10.0, 50.0, 50.0], [50.0, 10.0, 50.0]])
    gaps = lag.Gaps(dom, str(tmp_path / 'rows.json'))
    q = [0.1, 0.9, 0.0]
    assert gaps(q, q) == 0.0                                # ρ_q is optimal at q
    best = 10 * 0.9 + 50 * 0.1
    assert gaps([0.9, 0.1, 0.0], q) == pytest.approx((10 * 0.1 + 50 * 0.9 - best) / best)
    gaps([0.9, 0.1, 0.0], q)
    assert dom.syntheses == 2                               # one per distinct p
    gaps.save()
    again = lag.Gaps(dom, str(tmp_path / 'rows.json'))
    again([0.9, 0.1, 0.0], q)
    assert dom.syntheses == 2                               # read back from the cache
