"""The strategy library's trigger follows what the domain offers (issue 17 item 6): the
certified gap with Assumption 2, the distance to the held strategies' points without it."""
import numpy as np

from rsr_ros.core.library import (DEFAULT_DISTANCE_TV, DEFAULT_GAP_THRESHOLD, DistanceTrigger,
                                  GapTrigger, offline_held, StrategyLibrary, total_variation,
                                  trigger_for)

#: Two candidates over three inputs (points) with cost rows over two candidate points.
POINTS = [[0.6, 0.2, 0.2], [0.2, 0.6, 0.2]]
ROWS = [[1.0, 3.0], [3.0, 1.0]]


def no_assumption2():
    return StrategyLibrary(offline_held(ROWS, POINTS, ['a', 'b']))


def test_trigger_for_picks_by_assumption2():
    assert trigger_for(True) == GapTrigger(DEFAULT_GAP_THRESHOLD)
    assert trigger_for(False) == DistanceTrigger(DEFAULT_DISTANCE_TV)
    assert isinstance(no_assumption2().trigger, DistanceTrigger)
    ell = np.array([1.0, 1.0])
    lib = StrategyLibrary(offline_held(ROWS, [[1, 0], [0, 1]], ['a', 'b']), ell, 0.5)
    assert isinstance(lib.trigger, GapTrigger)


def test_distance_trigger_wants_points_far_from_every_known_one():
    lib = no_assumption2()
    near = [0.55, 0.25, 0.2]                         # 0.05 from candidate a
    far = [0.2, 0.2, 0.6]                            # 0.4 from both
    assert total_variation(near, POINTS[0]) <= DEFAULT_DISTANCE_TV
    assert lib.wanted(near) is None and lib.certificate(near) is None
    assert 'total variation 0.400' in lib.wanted(far)
    assert lib.wanted(far, 0.5) is None              # a threshold given replaces the default
    assert lib.wanted(far, None, [far]) is None      # an open or failed request counts
    lib.note(far, [2.0, 2.0])                        # synthesized there (kept or not)
    assert lib.wanted(far) is None and len(lib.points) == 1
    assert lib.trigger.covers(lib, near).tolist() == [True, False]
    assert abs(lib.trigger.distance(lib, [0.4, 0.4, 0.2]) - 0.2) < 1e-12
