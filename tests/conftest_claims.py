"""pytest plugin of tests/test_claims_at_scale.py: count the random designs checked.

Each claims test records ``("claims", (proposition, designs checked, violations))`` in its
``user_properties``; the counts travel with the test reports (also from pytest-xdist
workers to the controller) and are printed at the end of the session, one line per
proposition. The same line is also issued as a ``claims_designs.ClaimsChecked`` warning by
the test itself (``claims_designs.record``), so that it shows in the warnings summary of
any run, including xdist runs, where this plugin is not loaded on the controller process
(it would be if tests/conftest.py listed it in ``pytest_plugins``).
"""

from __future__ import annotations

__all__ = ["pytest_runtest_logreport", "pytest_terminal_summary"]

_COUNTS: dict[str, list[int]] = {}


def pytest_runtest_logreport(report) -> None:
    if report.when != "call":
        return
    for key, value in getattr(report, "user_properties", ()):
        if key == "claims":
            name, checked, violations = value
            total = _COUNTS.setdefault(name, [0, 0])
            total[0] += checked
            total[1] += violations


def pytest_terminal_summary(terminalreporter) -> None:
    if not _COUNTS:
        return
    terminalreporter.section("paper claims checked at scale (random admissible designs)")
    for name, (checked, violations) in sorted(_COUNTS.items()):
        terminalreporter.write_line(f"{checked:>7d} designs, {violations} violations: {name}")
