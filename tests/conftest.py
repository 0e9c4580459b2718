"""Shared test configuration: headless matplotlib, hypothesis profiles, fake paper modules."""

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
