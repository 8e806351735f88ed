"""
Shared pytest set-up for vbi_twin.

Every ROS 2 process a test starts keeps DDS discovery on this machine, and a test session can get
a ROS domain of its own so that parallel runs do not see each other's topics.
"""

import os
import random

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

# Inclusive range of the ROS domain ids a test session picks from.
ROS_DOMAIN_ID_MIN = 100
ROS_DOMAIN_ID_MAX = 200


@pytest.fixture(scope='session')
def ros_domain_id():
    """
    Pick a random ROS domain id for this test session and export it as ROS_DOMAIN_ID.

    Subprocesses started after the fixture inherit it, and so does rclpy.init() in this process.
    The previous value is restored at the end of the session.
    """
    domain_id = random.SystemRandom().randint(ROS_DOMAIN_ID_MIN, ROS_DOMAIN_ID_MAX)
    previous = os.environ.get('ROS_DOMAIN_ID')
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    try:
        yield domain_id
    finally:
        if previous is None:
            os.environ.pop('ROS_DOMAIN_ID', None)
        else:
            os.environ['ROS_DOMAIN_ID'] = previous


@pytest.fixture(autouse=True)
def _destroy_test_nodes(request, monkeypatch):
    """
    Destroy every rclpy node an integration test made in this process when the test ends.

    ``rclpy.shutdown(context=...)`` does not destroy a context's nodes: a node left alive keeps
    its DDS participant, and its transient-local publishers (``/vbi/crossings``, the bridge
    status) keep serving their last messages to the twins of later tests on the same domain.
    """
    if request.node.get_closest_marker('integration') is None:
        yield
        return
    import rclpy
    made = []
    create = rclpy.create_node

    def tracked(*args, **kwargs):
        node = create(*args, **kwargs)
        made.append(node)
        return node

    monkeypatch.setattr(rclpy, 'create_node', tracked)
    yield
    for node in made:
        try:
            node.destroy_node()
        except Exception:  # noqa: BLE001 - already destroyed, or its context is gone
            pass


# --------------------------------------------------------------------------- test tiers
#
# Every test is in exactly one tier (markers registered in setup.cfg):
#   unit         no ROS processes, no child process, no run of more than a few seconds: the
#                protocol machines, codecs, config, core, readers; `make test-fast` (pytest -m
#                unit), kept to seconds per file
#   integration  launches of the nodes, a live DDS graph in the test process, Dask, OpenSees, the
#                rerun binary and the headless viewer, the linters, child processes (the CLI, a
#                fresh interpreter, Node.js, process pools), whole studies and long runs
# A test is in the integration tier when its file is listed in INTEGRATION_FILES or its
# ``file::function`` in INTEGRATION_TESTS (every parametrization of that function), or when it
# carries ``@pytest.mark.integration`` itself; every other test is a unit test. `make test` runs
# the unit tier, then the integration tier.

#: Test files (names under tests/) whose every test is an integration test.
INTEGRATION_FILES = frozenset({
    'test_mcap_crash.py',           # MCAP writers in child processes, killed and signalled
    'test_mcap_ros_record.py',      # rclpy.init: a live graph (publishers, the raw recorder)
    'test_nodes_faults.py',         # vbi-twin launch (three node processes), killed nodes
    'test_nodes_lockstep.py',       # vbi-twin launch, 1 and 2 trucks
    'test_nodes_record.py',         # vbi-twin launch --record
    'test_nodes_traffic.py',        # vbi-twin launch --traffic, a live traffic topic
    'test_nodes_truck.py',          # rclpy.init: a truck node and a peer on a live graph
    'test_opensees_reference.py',   # OpenSeesPy
    'test_replay_resimulate.py',    # vbi-twin replay --resimulate: recorded runs run again
    'test_replay_ros.py',           # vbi-twin replay onto a live graph
    'test_replay_traffic.py',       # vbi-twin replay --resimulate of whole traffic recordings
    'test_rerun_screenshot.py',     # the native rerun viewer, headless (Vulkan software driver)
    'test_study_dask.py',           # a Dask LocalCluster
    'test_study_vehicle_model.py',  # a whole study (every vehicle model at every speed)
    'test_style.py',                # flake8 and pydocstyle over every source file
    'test_traffic_stability.py',    # long periodic traffic streams, energy audits per crossing
})

#: Single integration tests (``file::function``) of files that are otherwise unit tests.
INTEGRATION_TESTS = frozenset({
    # vbi-twin launch processes (bad parameters refused by the started nodes)
    'test_nodes_params.py::test_launch_refuses_bad_configuration',
    'test_nodes_params.py::test_nodes_exit_2_on_a_bad_parameter',
    # the rerun binary as a gRPC server, in a network namespace of its own
    'test_rerun_sink.py::test_grpc_destinations',
    # the kernels as pure Python in a second interpreter (minutes of stepping)
    'test_simulation.py::test_pure_python_kernels_match_compiled',
    # a process pool of two workers, each loading the kernels
    'test_study.py::test_serial_and_process_pool_give_identical_csvs',
    # a second interpreter that compiles every kernel into an empty numba cache
    'test_config_faults.py::test_first_crossing_reports_compilation_apart',
    # the CLI in child processes, its output piped into a reader that goes away
    'test_config_faults.py::test_closed_pipe_ends_quietly',
    'test_config_faults.py::test_pipe_into_head',
    # a fresh interpreter: what an import or the warm-up loads
    'test_core_purity.py::test_importing_core_loads_no_middleware',
    'test_drive.py::test_the_warm_up_loads_every_kernel_a_run_or_a_node_calls',
    'test_monitor_side.py::test_the_monitor_side_runs_without_ros',
    'test_study_plots.py::test_speed_figure_leaves_pyplot_and_the_backend_alone',
    # the Node.js MCAP reader (tests/js) in a child process
    'test_mcap_rosbag2.py::test_foxglove_typescript_reader_decodes_every_message',
    'test_mcap_rosbag2.py::test_foxglove_reader_on_recovered_file',
    # process pools
    'test_fleet_traffic.py::test_processes_give_the_serial_bytes',
    'test_study_figures.py::test_pool_draws_the_same_pngs_as_serial',
    'test_study_figures.py::test_pool_draws_the_figures_of_each_study_beside_the_runs',
    # whole studies and estimations through the CLI (every case, the figures)
    'test_bwim_cli.py::test_feed_mode_prints_the_cost323_table',
    'test_estimate_cli.py::test_json_has_the_documented_keys_and_recovers_the_truth',
    'test_estimate_cli.py::test_mcmc_reports_posterior_quantiles_near_the_least_squares_fit',
    'test_fleet_traffic.py::test_parquet_table_holds_the_csv_values',
    'test_study.py::test_reduced_soil_modulus_study_end_to_end',
    'test_study_settlement.py::test_tiny_settlement_study_end_to_end',
    # long runs: many full crossings (convergence, statistics over seeds, whole studies twice)
    'test_bwim_twin.py::test_static_within_a_few_percent_and_the_dynamic_twin_improves_it',
    'test_bwim_twin.py::test_the_estimator_as_the_dynamic_stage',
    'test_estimate_lm.py::test_exponential_fit_95_percent_intervals_cover_the_truth',
    'test_bwim_twin.py::test_speed_and_spacings_estimated_from_the_signals',
    'test_estimate_recovery.py::test_95_percent_intervals_cover_the_truth_for_most_noise_seeds',
    ('test_updating_batched.py::'
     'test_runs_the_batched_kernel_does_not_cover_fall_back_to_one_by_one'),
    'test_mcap_to_rrd.py::test_to_rrd_does_not_depend_on_the_file_order',
    'test_simulation.py::test_case_study_converges_in_dt_and_mesh',
    'test_study.py::test_roughness_statistics',
    'test_study_batch.py::test_batched_chunk_csv_is_byte_identical_to_one_by_one',
    'test_tensionless_dynamic.py::test_iterated_coupling_with_contact',
    'test_traffic_stream.py::test_memory_is_bounded_by_the_segment_length',
})


def tier_of(item) -> str:
    """Return ``'unit'`` or ``'integration'``: the tier of one collected test."""
    explicit = {m.name for m in item.iter_markers() if m.name in ('unit', 'integration')}
    if len(explicit) == 2:
        raise pytest.UsageError(f'{item.nodeid} is marked both unit and integration')
    name = item.path.name
    if name in INTEGRATION_FILES and explicit == {'unit'}:
        raise pytest.UsageError(f'{item.nodeid} is marked unit in a file of INTEGRATION_FILES')
    if explicit:
        return explicit.pop()
    function = getattr(item, 'originalname', None) or item.name
    if name in INTEGRATION_FILES or f'{name}::{function}' in INTEGRATION_TESTS:
        return 'integration'
    return 'unit'


def pytest_ignore_collect(collection_path, config):
    """
    Skip the files of INTEGRATION_FILES when only the unit tier runs (``-m unit``).

    They hold no unit test, and importing them (rclpy, OpenSeesPy, Dask) costs seconds.
    """
    if config.getoption('markexpr', '').strip() == 'unit' \
            and collection_path.name in INTEGRATION_FILES:
        return True
    return None


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """
    Mark every test with its tier; in a run of both tiers the unit tests come first.

    Runs before the ``-m`` selection (``tryfirst``), which reads these markers.
    """
    tiers = {}
    for item in items:
        tiers[item.nodeid] = tier_of(item)
        item.add_marker(tiers[item.nodeid])
    items.sort(key=lambda item: tiers[item.nodeid] == 'integration')
