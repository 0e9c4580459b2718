"""Shared test configuration: headless matplotlib, hypothesis profiles, fake paper modules,
the quick subset (``-m "not slow"``)."""

import math
import os
import sys

import matplotlib
import pytest
from hypothesis import HealthCheck, settings

matplotlib.use("Agg")

settings.register_profile(
    "default",
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    print_blob=True,
)
settings.register_profile(
    "ci",
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
    print_blob=True,
)
settings.load_profile("ci" if os.environ.get("CI") else "default")

QUICK_SHARE = 4
"""The quick subset runs a quarter of each property's examples (at least
:data:`QUICK_MIN_EXAMPLES`); the full suite runs them all."""
QUICK_MIN_EXAMPLES = 2

settings.register_profile("quick", parent=settings.get_profile(settings.get_current_profile_name()),
                          max_examples=100 // QUICK_SHARE)

pytest_plugins = ["conftest_claims"]


@pytest.fixture
def fake_paper(tmp_path, monkeypatch):
    """``add(name, source)``: an extra module on robustpi.paper's path, removed afterwards."""
    import robustpi as rp

    pkg = tmp_path / "fakepaper"
    pkg.mkdir()
    monkeypatch.setattr(rp.paper, "__path__", [*rp.paper.__path__, str(pkg)])
    created: list[str] = []

    def add(name: str, source: str) -> None:
        (pkg / f"{name}.py").write_text(source)
        created.append(f"robustpi.paper.{name}")

    yield add
    for mod in created:
        sys.modules.pop(mod, None)


# -- the quick subset: ``python -m pytest -m "not slow"`` ------------------------------------
# Whole modules and single tests that take seconds each (measured with --durations on 2 cores)
# are marked slow here, in one place; CI runs everything. A test marked in its own file with
# @pytest.mark.slow counts too. An entry with parameters ("test_x.py::test_y[a-b]") marks that
# case alone. The quick subset also runs a quarter of each property's hypothesis examples.
SLOW_MODULES = {
    "test_claims_at_scale.py",  # 1,020 random designs per claim
    "test_notebooks.py",  # every notebook, in a kernel
    "test_distributed.py",  # a dask LocalCluster, workers killed
    "test_cli_fuzz_chain.py",  # 240 malformed chain specs
    "test_cli_soak.py",  # a bounded soak of the CLI and the API
    "test_codegen_robust.py",  # 10^4 hostile calls per form under sanitizers
    "test_pil.py",  # firmware under QEMU
}
QUICK_TESTS = {
    # the quick part of a slow module (the others have none: each of their tests needs a
    # kernel, a cluster, a sanitizer build, an emulator or a soak of seconds)
    "test_claims_at_scale.py::test_prop3_shrink",  # a few random designs, shrunk on failure
    "test_cli_fuzz_chain.py::test_named_hostile_chain_specs",
    "test_cli_fuzz_chain.py::test_tampered_saved_chain_design_is_refused",
}
SLOW_TESTS = {
    "test_sample_bdf.py::test_external_inputs_take_each_samples_time",
    "test_sample_bdf.py::test_the_stack_costs_about_its_hardest_sample",
    "test_sample_bdf.py::test_each_sample_is_integrated_as_scipy_integrates_it_alone",
    "test_sample_bdf.py::test_each_sample_takes_scipys_steps",
    "test_sample_bdf.py::test_results_do_not_depend_on_chunks_or_stack_mates",
    "test_codegen_chain.py::test_sampling_check_predicts_the_sampled_chain",
    "test_codegen_chain.py::test_chain6_sampled_loop_keeps_the_reported_bound",
    "test_cli.py::test_shipped_first_order_spec_passes_end_to_end",
    "test_cli.py::test_spec_expressions_that_cannot_be_evaluated_exit_2",
    "test_cli.py::test_reproduce_example1_end_to_end",
    "test_design.py::test_first_order_with_uncertain_input_gain_cli_python_and_design_function_agree",
    "test_design.py::test_same_gains_from_cli_python_and_the_design_function",
    "test_design_chain.py::test_chain6_same_design_from_cli_python_and_design_chain",
    "test_design_chain.py::test_random_chain_specs_round_trip_and_match_design_chain",
    "test_design_time_limit.py::test_a_generous_limit_gives_the_results_of_no_limit",
    "test_lyapunov.py::test_design_lambdas_reaches_the_supremum_and_respects_lam_max",
    "test_lyapunov.py::test_certified_kappa_by_order_and_design_optimality",
    "test_lyapunov.py::test_certified_kappa_never_exceeds_the_simulated_one",
    "test_cli_fuzz.py::test_fifo_spec_and_debug_through_the_real_process",
    "test_cli_fuzz.py::test_seeded_fuzz_of_hostile_but_valid_perturbations",
    "test_cascade.py::test_run_writes_figure_and_passes",
    "test_baselines.py::test_twisting_drives_double_integrator_to_origin_in_finite_time",
    "test_example1.py::test_example_script",
    "test_chain.py::test_chain6_run_verifies_and_writes_figure",
    "test_verify.py::test_dask_executor_equals_serial",
    "test_chain_tracking.py::test_tracking_c_flies_the_closed_loop",
    "test_pendulum.py::test_example2_run_reproduces_figure2",
    "test_accuracy.py::test_stated_accuracy_every_loop",
    "test_accuracy.py::test_outputs_recorded_while_solving_are_the_per_time_evaluation",
    # measured in CPU seconds (self and child processes) of a quick run on 2 cores; the
    # quick subset keeps a case of each (of the signals, a terminal's Ctrl-C: SIGINT to the
    # process group, and SIGINT to an example script)
    "test_cli_signals.py::test_signal_stops_reproduce_with_no_process_or_half_file_left"
    "[TERM-pid-j2]",
    "test_cli_signals.py::test_signal_stops_reproduce_with_no_process_or_half_file_left"
    "[INT-pid-j2]",
    "test_cli_signals.py::test_signal_stops_reproduce_with_no_process_or_half_file_left"
    "[TERM-pid-j1]",
    "test_cli_signals.py::test_signal_stops_an_example_script[TERM]",
    "test_cli.py::test_bad_spec_through_the_real_process",  # in-process: BAD_SPECS
    "test_cli.py::test_non_utf8_spec_exits_2",  # a real process; test_console_script stays
    "test_design_time_limit.py::test_one_budget_over_design_and_verification",
    "test_design_time_limit.py::test_spec_limit_of_the_verification_from_python_names_the_key",
    *(f"test_codegen_chain.py::test_chain_c_agrees_with_python[{n}-{form}-{method}]"
      for n in (2, 8) for form in ("cancel", "printed") for method in ("explicit", "implicit")),
    *(f"test_chain_tracking.py::test_tracking_c_agrees_with_python[3-{form}-{method}]"
      for form in ("cancel", "printed") for method in ("explicit", "implicit", "estimate")),
    "example1.py::robustpi.paper.example1.run",  # test_example1.py runs it too
}


def _quick_run(config) -> bool:
    """A run that deselects the slow tests (``-m "not slow"``) and names no hypothesis profile."""
    markexpr = " ".join((config.getoption("markexpr", "") or "").split())
    return "not slow" in markexpr and not config.getoption("hypothesis_profile", None)


def pytest_configure(config):
    # the quick subset: the "quick" hypothesis profile, a quarter of the examples
    if _quick_run(config):
        settings.load_profile("quick")


def _quicken(item) -> None:
    """In a quick run, a property with its own ``@settings(max_examples=n)`` runs n/4 of them;
    one without its own settings has the "quick" profile's 25 already."""
    test = getattr(item, "obj", None)
    test = getattr(test, "__func__", test)
    own = getattr(test, "_hypothesis_internal_use_settings", None)
    if (not getattr(test, "is_hypothesis_test", False) or own is None
            or own is settings.default or getattr(test, "_quick_examples", False)):
        return
    quick = max(QUICK_MIN_EXAMPLES, math.ceil(own.max_examples / QUICK_SHARE))
    if quick < own.max_examples:
        test._hypothesis_internal_use_settings = settings(own, max_examples=quick)
    test._quick_examples = True  # once per function, whatever its parameters


def pytest_collection_modifyitems(config, items):
    slow = pytest.mark.slow
    quick = _quick_run(config)
    for item in items:
        module = item.nodeid.split("::", 1)[0].rsplit("/", 1)[-1]
        name = item.originalname if hasattr(item, "originalname") else item.name
        in_slow_module = module in SLOW_MODULES and f"{module}::{name}" not in QUICK_TESTS
        if (in_slow_module or f"{module}::{name}" in SLOW_TESTS
                or f"{module}::{item.name}" in SLOW_TESTS):
            item.add_marker(slow)
        elif quick:
            _quicken(item)
