"""The suite under pytest-xdist (pytest.ini: ``--dist loadfile --no-loadscope-reorder``).

Each test module goes to one worker as a whole, so its module-scoped fixtures are built
once, and the modules run longest first by RECORDED_S, so that the two workers finish
together instead of one starting a minute-long loop when the other is done.  ``once``
builds a session fixture that tests in several modules read (SHARED_SESSION_FIXTURES) once
per run, whichever worker asks first; the others wait for it and read it.  The order
changes no test: a module keeps its tests in collection order.  (xdist_group marks would
not do: xdist 3.8's loadgroup suffix is lost under pytest 9, whose items have no _nodeid.)
conftest.py imports the hook.
"""
import fcntl
import os
import pickle

import pytest

#: Session-scoped fixtures (conftest.py) that take seconds to minutes, built through ``once``.
#: The cheap ones (``files``) are built on each worker instead.
SHARED_SESSION_FIXTURES = ('colcon_install', 'demo_loop', 'demo_policies')
#: Seconds of the slowest tests, fixtures built in them included (``pytest --durations`` with
#: two workers on the 2-core machine, 2026-12-24).  Only the ranking matters; a test not
#: named here counts DEFAULT_S.
RECORDED_S = {
    # demo_policies: built where its first reader runs; list only that one, so the other
    # readers (test_common_random_numbers, test_comparison) come later and find it built
    'test/test_closed_loop.py::test_policies_meet_the_same_humans': 62.0,
    'test/test_lint.py::test_flake8': 56.0,
    'test/test_replay_provenance.py::test_plain_replay_of_the_demos_own_log': 50.0,
    'test/test_uam.py::test_experiment_is_reproducible_and_violation_free': 40.0,
    # builds lock_step_runs (the horizon and the per-step loop) that the equality test reads
    'test/test_closed_loop.py::test_ros_multi_process_loop': 72.0,
    'test/test_campaign.py::test_cli_writes_json_and_rejects_bad_input': 12.0,
    'test/test_uam.py::test_syntheses_past_the_time_limit_leave_the_runs_on_theta_tau': 26.0,
    'test/test_nodes_multiprocess.py::test_belief_and_switcher_processes_follow_the_core': 25.0,
    'test/test_shutdown.py::test_every_node_exits_0_on_sigint_and_sigterm[direct]': 26.0,
    'test/test_shutdown.py::test_every_node_exits_0_on_sigint_and_sigterm[background]': 19.0,
    'test/test_package.py::test_colcon_build_installs_index_marker_and_executables': 7.0,
    'test/test_library_engine.py::'
    'test_a_held_strategy_is_adopted_at_the_decision_its_message_names': 22.0,
    'test/test_library_engine.py::test_stats_count_the_adoptions_and_the_cap_bounds_the_set':
        14.0,
    'test/test_library_engine.py::test_a_slow_worker_changes_no_decision': 12.0,
    'test/test_replay_provenance.py::test_from_files_plays_the_domain_its_bundle_was_made_for':
        22.0,
    'test/test_replay.py::test_replay_plays_the_domain_the_log_names': 21.0,
    'test/test_replay.py::test_log_opens_with_rosbags_and_mcap_ros2': 10.0,
    'test/test_closed_loop.py::test_same_seed_identical_record_sequence': 17.0,
    'test/test_closed_loop.py::test_battery_never_empties_over_five_rounds': 16.0,
    'test/test_uam.py::test_each_candidate_optimal_at_its_own_p': 20.0,
    'test/test_switcher_node.py::test_bad_bundle_exits_with_one_line': 17.0,
    'test/test_horizon.py::test_no_decision_outside_the_horizon_in_the_engine': 17.0,
    'test/test_campaign.py::test_campaign_rows_are_safe_and_see_every_injected_breach': 17.0,
    'test/test_robot_runtime_information.py::'
    'test_theorem1_bounds_hold_against_exact_resynthesis': 14.0,
    'test/test_robot_runtime_information.py::'
    'test_assumption2_holds_numerically_for_each_strategy': 14.0,
    'test/test_library_worker.py::'
    'test_deterministic_decisions_do_not_depend_on_the_workers_speed': 18.0,
    'test/test_verify_switching.py::test_random_games_theta_always_verifies': 10.0,
    'test/test_liveness_bound.py::'
    'test_a_round_with_the_misses_the_game_allows_is_no_liveness_violation': 10.0,
    'test/test_campaign.py::test_a_dask_cluster_gives_the_local_rows': 9.0,
    'test/test_lint.py::test_pep257': 7.5,
}
#: Seconds counted for a test RECORDED_S does not name (most take well under a second).
DEFAULT_S = 0.3


def once(tmp_path_factory, name: str, build):
    """``build()`` once per test run, shared by the xdist workers through a pickle in the
    run's base temporary folder (an flock serializes them); without xdist, just ``build()``."""
    assert name in SHARED_SESSION_FIXTURES, name
    if not os.environ.get('PYTEST_XDIST_WORKER'):
        return build()
    root = tmp_path_factory.getbasetemp().parent       # the run's, above popen-gwN
    path = root / f'{name}.pickle'
    with open(root / f'{name}.lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if path.exists():
            return pickle.loads(path.read_bytes())
        value = build()
        path.write_bytes(pickle.dumps(value))
        return value


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Order the modules longest first (RECORDED_S), each keeping its tests' order."""
    modules = {}
    for item in items:
        modules.setdefault(item.nodeid.split('::')[0], []).append(item)
    order = sorted(modules.values(),
                   key=lambda unit: -sum(RECORDED_S.get(i.nodeid, DEFAULT_S) for i in unit))
    items[:] = [item for unit in order for item in unit]
