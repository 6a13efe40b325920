"""Shared fixtures: a private rclpy Context per test, isolated DDS domain and logs.

Test tiers (markers registered in setup.cfg, ``--strict-markers``): ``dds`` (rclpy / DDS:
in-process nodes, a Context, a graph run in-process), ``subprocess`` (starts processes: CLI
subprocesses, multi-process graphs, node executables, process pools), ``build`` (colcon
build / packaging). A test that uses the ``ros_env`` or ``ros_context`` fixture is marked
``dds`` here and one that uses ``colcon_install`` ``build``, whatever its module says; the
other cases carry their marks in the test modules. ``slow`` (:data:`SLOW`) marks the pure
tests that take a second or more. ``make test-fast`` runs the rest.

An ``importorskip`` of one of the project's own modules that fails is reported as a failure
(:data:`PROJECT_PACKAGES`): a broken module must never pass as a skip.
"""
from __future__ import annotations

import re
import time

import pytest

#: Fixture -> the marks a test that uses it (directly or through another fixture) gets.
FIXTURE_MARKS = {
    'ros_env': ('dds',),
    'ros_context': ('dds',),
    'colcon_install': ('build', 'subprocess'),
}

#: Pure tests that take about a second or more each here (2 shared cores, ``--durations``):
#: marked ``slow`` so that ``make test-fast`` stays under a minute. ``make test`` runs them.
#: ``module::function`` (every parametrization of the function).
SLOW = frozenset([
    'test_bad_input.py::test_bad_input_is_one_line',
    'test_bag.py::test_recover_every_truncation_point_gives_a_prefix',
    'test_blas.py::test_blas_thread_count_changes_only_the_rounding',
    'test_coupled.py::test_bond_graph_coupled_model_matches_newton_euler',
    'test_coupled.py::test_compare_reports_errors_growing_with_mass_ratio',
    'test_damage_cli.py::test_block_size_bit_identical',
    'test_damage_cli.py::test_block_size_bit_identical_with_margins',
    'test_damage_cli.py::test_exact_sum_is_fsum_for_any_split',
    'test_damage_cli.py::test_sn_options_and_margins_match_independent_reference',
    'test_fatigue_stage.py::test_channels_and_reference_damage_any_split',
    'test_imports.py::test_fatigue_node_imports_nothing_from_suspension_sim',
    'test_imports.py::test_no_import_cycle',
    'test_imports.py::test_the_walk_sees_the_project',
    'test_lti.py::test_equals_lsim',
    'test_lti.py::test_long_blocks_span_several_internal_segments',
    'test_margins.py::test_fatigue_stage_summary_margins_any_split',
    'test_miner.py::test_block_accounting_provisional_is_the_package_damage_of_the_prefix',
    'test_miner.py::test_damage_equals_reference_any_split',
    'test_modal.py::test_modes_cli_json_and_plot',
    'test_modal_participation.py::test_identical_tracks_give_roll_no_weight',
    'test_outdir.py::test_a_directory_of_the_user_survives',
    'test_pipeline.py::test_run_equals_feeding_block_by_block',
    'test_plate_fe.py::test_component_model_layout_symmetry_and_cache',
    'test_plate_fe.py::test_inertia_relief_equilibrium_and_support_independence',
    'test_presets.py::test_preset_is_the_documented_case',
    'test_purity.py::test_no_rclpy_outside_nodes',
    'test_rainflow.py::test_long_random_random_blocks_with_state_roundtrip',
    'test_rainflow.py::test_property_any_split_equals_package',
    'test_rainflow.py::test_property_vectorised_prepass_on_tiny_inputs',
    'test_rainflow_bank.py::test_equals_package_for_any_block',
    'test_report_plots.py::test_mount_forces_one_panel_per_mount_and_axis',
    'test_report_plots.py::test_road_psd_in_band_with_class_labels_apart',
    'test_road.py::test_bit_identical_for_any_block_split',
    'test_road.py::test_correlated_coherence_matches_isotropic_model',
    'test_road.py::test_identical_and_independent_tracks',
    'test_road.py::test_psd_per_octave_and_rms_for_every_class',
    'test_road_cli.py::test_road_csv_json_and_plot',
    'test_stress.py::test_from_params_plate_fe_default',
    'test_study.py::test_miner_aggregation_interval_and_duty_cycle',
    'test_study.py::test_study_cli_writes_tables_and_plots',
    'test_vehicle_models.py::test_component_model_static_and_rigid_limits',
    'test_vehicle_models.py::test_random_parameters_match_reference',
    'test_vehicle_models.py::test_state_counts_and_zero_eigenvalue',
    'test_vehicle_models.py::test_thesis_parameters_match_reference',
    'test_vehicle_road_events.py::test_events_load_the_vehicle_as_the_elevation_driven_reference',
    'test_vehicle_road_events.py::test_random_road_class_c_equals_the_elevation_driven_reference',
    'test_vehicle_road_events.py::test_thesis_steps_with_the_table_3_1_vehicle_and_seat',
    'test_vehicle_road_events.py::test_tyre_pull_on_class_d_agrees_with_the_gaussian_estimate',
])


def pytest_collection_modifyitems(config, items):
    """Mark tests by the fixtures they use (:data:`FIXTURE_MARKS`) and :data:`SLOW`."""
    for item in items:
        if f'{item.path.name}::{getattr(item, "originalname", item.name)}' in SLOW:
            item.add_marker(pytest.mark.slow)
        used = set(getattr(item, 'fixturenames', ()))
        for fixture, marks in FIXTURE_MARKS.items():
            if fixture in used:
                for mark in marks:
                    if item.get_closest_marker(mark) is None:
                        item.add_marker(getattr(pytest.mark, mark))


#: The project's own packages: ``importorskip`` of one of them that fails is a failure.
PROJECT_PACKAGES = ('fatigue_node', 'msg_tools', 'suspension_fatigue', 'suspension_sim')
_PROJECT_IMPORT_SKIP = re.compile(r"could not import '(?:%s)(?:\.|')" % '|'.join(PROJECT_PACKAGES))


def _project_import_skip_fails(report):
    """Turn a skip for a project module that did not import into a failure (a broken module of
    the project must fail, never skip); optional third-party packages may still skip.
    """
    longrepr = report.longrepr
    if report.skipped and isinstance(longrepr, tuple) and _PROJECT_IMPORT_SKIP.search(
            str(longrepr[2])):
        report.outcome = 'failed'
        report.longrepr = (f'{longrepr[0]}:{longrepr[1]}: {longrepr[2]} (a project module that '
                           'fails to import is a failure, not a skip)')
    return report


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    return _project_import_skip_fails((yield))


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector):
    return _project_import_skip_fails((yield))


@pytest.fixture
def ros_env(tmp_path, monkeypatch):
    """Environment for anything ROS: own domain id, own log dir, localhost-only discovery.

    The domain comes from the runs' own allocator (``msg_tools.domain``): locked for the test's
    lifetime and free of live DDS participants, so concurrent pytest processes and runs of the
    tool on this host never share it.
    """
    from msg_tools.domain import allocate_domain
    lease = allocate_domain()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
    monkeypatch.setenv('ROS_LOG_DIR', str(tmp_path / 'ros_log'))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    try:
        yield {'domain_id': lease.domain_id, 'log_dir': tmp_path / 'ros_log'}
    finally:
        lease.close()


@pytest.fixture
def ros_context(ros_env):
    """A private, initialised rclpy Context (shut down after the test)."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_env['domain_id'])
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def spin_until(executor, condition, timeout_sec: float = 10.0, step_sec: float = 0.02):
    """Spin ``executor`` until ``condition()`` is true; raise TimeoutError at the deadline.

    No bare sleeps: each iteration waits inside ``spin_once`` for work.
    """
    deadline = time.monotonic() + timeout_sec
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f'condition not met within {timeout_sec} s')
        executor.spin_once(timeout_sec=step_sec)
    return True


@pytest.fixture
def spin():
    """The :func:`spin_until` helper as a fixture."""
    return spin_until
