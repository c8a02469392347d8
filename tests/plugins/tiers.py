"""The test tiers: every test gets exactly one of the markers ``fast``, ``fmu``, ``cli``, ``slow``.

* ``fast``: unit tests of the model and the master's logic; no FMU is built or loaded and no
  subprocess is started (``pytest -m fast`` runs them in well under a minute);
* ``fmu``: tests that build or load FMUs in the test process (the session builds the
  project's FMUs once, which takes a minute or more on a clean checkout);
* ``cli``: tests that run ``python -m cosim`` (or another program) in a subprocess;
* ``slow``: long runs (whole experiments, third-party masters, the C hosts).

The tier of a test is its module's in :data:`MODULE_TIERS`, unless the test (or its module,
through ``pytestmark``) carries one of the tier markers itself: a test that differs from its
module says so where it is written. A test module missing from the table, or a test with two
tier markers, is a collection error: the tiers stay complete as tests are added.
"""

from __future__ import annotations

from pathlib import Path

import pytest

__all__ = ["TIERS", "MODULE_TIERS", "tiers_of"]

TIERS = ("fast", "fmu", "cli", "slow")

#: test module (path relative to tests/) -> its tier
MODULE_TIERS: dict[str, str] = {
    # unit tests: the model, the scenario's logic, the master's algorithms, sources read as text
    "test_adapter_policy.py": "fast",
    "test_adapter_tables.py": "fast",
    "test_adaptive_mutants.py": "fast",
    "test_algorithm_interface.py": "fast",
    "test_algorithm_mutants.py": "fast",
    "test_c_front_source.py": "fast",
    "test_connections_mutants.py": "fast",
    "test_control_edges_mutants.py": "fast",
    "test_control_loop_mutants.py": "fast",
    "test_control_mutants.py": "fast",
    "test_control_overflow_mutants.py": "fast",
    "test_control_vectors_mutants.py": "fast",
    "test_ctc.py": "fast",
    "test_delays_mutants.py": "fast",
    "test_design_cli_input.py": "fast",
    "test_doc_rules.py": "fast",
    "test_doc_markers.py": "fast",
    "test_docs_results.py": "fast",
    "test_docs_results_robustness.py": "fast",
    "test_docs_wording.py": "fast",
    "test_docstrings.py": "fast",
    "test_dynamics.py": "fast",
    "test_execution_mutants.py": "fast",
    "test_dynamics_mutants.py": "fast",
    "test_dynamics_vectors_mutants.py": "fast",
    "test_dynamics_state_mutants.py": "fast",
    "test_fake_instance.py": "fast",
    "test_kinematics.py": "fast",
    "test_kinematics_mutants.py": "fast",
    "test_limits.py": "fast",
    "test_loops_mutants.py": "fast",
    "test_master_rules.py": "fast",
    "test_metrics.py": "fast",
    "test_metrics_edges.py": "fast",
    "test_metrics_mutants.py": "fast",
    "test_mutation_survivors.py": "fast",
    "test_model_textbook.py": "fast",
    "test_native_mutants.py": "fast",
    "test_parameter_set_files.py": "fast",
    "test_packaging.py": "fast",
    "test_parameters.py": "fast",
    "test_parameters_mutants.py": "fast",
    "test_payload_model.py": "fast",
    "test_performance_page.py": "fast",
    "test_plant_model.py": "fast",
    "test_plant_modes.py": "fast",
    "test_plant_mutants.py": "fast",
    "test_plant_survivors_mutants.py": "fast",
    "test_robustness_mc_figure.py": "fast",
    "test_figure_units.py": "fast",
    "test_reference_docs.py": "fast",
    "test_rollback_waveform_edges.py": "fast",
    "test_rollback_mutants.py": "fast",
    "test_schedule_mutants.py": "fast",
    "test_stability.py": "fast",
    "test_stability_mutants.py": "fast",
    "test_ts_model_bounds_mutants.py": "fast",
    "test_ts_model_mutants.py": "fast",
    "test_tiers.py": "fast",
    "test_trajectory.py": "fast",
    "test_trajectory_mutants.py": "fast",
    "test_waveform_mutants.py": "fast",
    "test_waveform_refusal_lists.py": "fast",
    # FMUs built or loaded in the test process
    "test_adaptive_step.py": "fmu",
    "test_algebraic_loops.py": "fmu",
    "test_compiled_models.py": "fmu",
    "test_controllers_fmu.py": "fmu",
    "test_fmu_extreme_values.py": "fmu",
    "test_fmu_quality.py": "fmu",
    "test_fmubuild.py": "fmu",
    "test_master.py": "fmu",
    "test_native_output_cache.py": "fmu",
    "test_output_rows.py": "fmu",
    "test_parameter_effects.py": "fmu",
    "test_pacing.py": "fmu",
    "test_parameter_sets.py": "fmu",
    "test_plant_fmu.py": "fmu",
    "test_prepare.py": "fmu",
    "test_robustness.py": "fmu",
    "test_rollback.py": "fmu",
    "test_scenario.py": "fmu",
    "test_scenario_ssp.py": "fmu",
    "test_ssp_export.py": "fmu",
    "test_streaming.py": "fmu",
    "test_table1_input.py": "fmu",
    "test_waveform.py": "fmu",
    # the command line or another program in a subprocess
    "test_c_front_states.py": "cli",
    "test_cli.py": "cli",
    "test_cli_input_edges.py": "cli",
    "test_docs_results_source.py": "cli",
    "test_docs_results_robustness_source.py": "cli",
    "test_interface_doc.py": "cli",
    "test_install.py": "cli",
    "test_fmi3_messages.py": "cli",
    "test_fmu_rules.py": "cli",
    "test_float_text.py": "cli",
    "test_fmu_state_experiment.py": "cli",
    "test_fmu_state_pointers.py": "cli",
    "test_interrupts.py": "cli",
    "test_native_loop.py": "cli",
    "test_native_shim.py": "cli",
    "test_outcomes.py": "cli",
    "test_parameter_sets_cli.py": "cli",
    "test_plant_fmu_cycles.py": "cli",
    "test_plant_fmu_faults.py": "cli",
    "test_run_figures.py": "fast",
    "test_second_signal.py": "fast",
    "test_fmu_status_functions.py": "fmu",
    "test_study_grows.py": "cli",
    "test_study_figures.py": "fast",
    "test_run_summary.py": "fast",
    "test_design_end_to_end.py": "slow",
    "test_doc_commands.py": "slow",  # every marked command block of the docs, run
    "test_plotting.py": "cli",
    "test_process_tmp_dir.py": "cli",
    "test_refusals.py": "cli",
    "test_shared_interpreter.py": "cli",
    "test_ssp_input_edges.py": "cli",
    "test_streaming_kill.py": "cli",
    "test_structure.py": "cli",  # git ls-files
    "test_sweep_input_edges.py": "cli",
    "hostile/test_data_files.py": "cli",
    "hostile/test_design_refusals.py": "cli",
    "hostile/test_refusal_rules.py": "cli",
    "hostile/test_streaming_faults.py": "cli",
    # long runs: whole experiments, third-party masters and importers, the C hosts
    "test_c_host.py": "slow",
    "test_fmi3_fmus.py": "slow",
    "test_foreign_importers.py": "slow",
    "test_libcosim_equality.py": "slow",
    "test_libcosim_fault.py": "slow",
    "test_ssp_omsimulator_ecos.py": "slow",
    "test_open_loop_defaults.py": "slow",
    "test_paper_scenario.py": "slow",
    "test_pdc.py": "slow",  # no FMU, but LMI designs: about 20 s
    "test_pdc_certificate.py": "fast",
    "test_pdc_given_design.py": "slow",  # two LMI designs, the paper's system run ten times
    "test_portable_fmus.py": "slow",
    "test_sweep.py": "slow",
    "test_table1.py": "slow",
}

TESTS = Path(__file__).resolve().parent.parent
_SEEN = pytest.StashKey[dict]()


def tiers_of(item: pytest.Item) -> list[str]:
    """The tier markers ``item`` carries (exactly one after collection)."""
    return [m.name for m in item.iter_markers() if m.name in TIERS]


def module_key(path: Path) -> str:
    """``path`` relative to tests/, with forward slashes (the key of :data:`MODULE_TIERS`);
    a file outside tests/ keeps its full path (it has no tier: an error names it)."""
    path = Path(path).resolve()
    return path.relative_to(TESTS).as_posix() if path.is_relative_to(TESTS) else str(path)


def pytest_configure(config: pytest.Config) -> None:
    config.stash[_SEEN] = {}


# first, so that ``-m fast`` (the mark plugin's deselection) sees the markers
@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    errors = []
    seen = config.stash[_SEEN]
    for item in items:
        have = tiers_of(item)
        if not have:
            key = module_key(item.path)
            tier = MODULE_TIERS.get(key)
            if tier is None:
                errors.append(f"{key}: no tier (add it to MODULE_TIERS in {__name__})")
                continue
            item.add_marker(getattr(pytest.mark, tier))
            have = [tier]
        elif len(have) > 1:
            errors.append(f"{item.nodeid}: several tier markers {have}, one allowed")
        seen[item.nodeid] = (tuple(have), tuple(getattr(item, "fixturenames", ())))
    if errors:
        raise pytest.UsageError("test tiers:\n  " + "\n  ".join(sorted(set(errors))))


def collected_tiers(config: pytest.Config) -> dict[str, tuple[tuple[str, ...], ...]]:
    """``{node id: (its tier markers, the fixtures it asks for)}`` for every test collected in
    this session, those that ``-m`` or ``-k`` deselect included."""
    return dict(config.stash[_SEEN])
