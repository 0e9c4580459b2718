"""Execute every examples/*.ipynb headless (issue 7).

Each notebook runs in a fresh kernel of the interpreter running the tests: a
kernel spec named ``python3`` pointing at ``sys.executable`` is written into a
temporary JUPYTER_PATH, which takes precedence over any installed spec, so the
notebooks import the robustpi under test. The notebooks assert the paper's
claims themselves (conditions, bounds, band after the transient), so a
notebook that runs but computes something wrong fails here too.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat", reason="the test extra installs nbformat")
nbclient = pytest.importorskip("nbclient", reason="the test extra installs nbclient")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "examples").glob("*.ipynb"))


#: Wall-clock limit of one cell (s). The slowest cell takes under 10 s on a quiet machine.
CELL_TIMEOUT = 120


def _execute(read, tmp_path):
    """Run the notebook ``read()`` returns in a fresh kernel; once more in a new kernel if the
    kernel dies or a cell times out. One CI run saw a kernel sit idle for minutes with the
    client waiting (a lost message between them, not reproducible); a notebook that really
    hangs or fails does so twice and fails the test."""
    def run():
        nb = read()
        nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT, kernel_name="python3",
                                resources={"metadata": {"path": str(tmp_path)}}).execute()
        return nb

    try:
        return run()
    except (nbclient.exceptions.CellTimeoutError, nbclient.exceptions.DeadKernelError) as err:
        warnings.warn(f"notebook kernel stalled ({type(err).__name__}); retrying once",
                      stacklevel=2)
    return run()


@pytest.fixture(scope="module")
def kernel_env(tmp_path_factory):
    """A JUPYTER_PATH whose ``python3`` kernel is this interpreter."""
    pytest.importorskip("ipykernel", reason="the test extra installs ipykernel")
    base = tmp_path_factory.mktemp("jupyter")
    spec_dir = base / "kernels" / "python3"
    spec_dir.mkdir(parents=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (robustpi tests)",
        "language": "python",
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    return base


def test_every_paper_example_has_a_notebook():
    names = {p.stem for p in NOTEBOOKS}
    assert {"tour", "tuning_interactive", "example1", "cascade"} <= names
    from robustpi.cli import discover_examples

    for example in discover_examples():
        if example.startswith("example") and example != "example1":
            assert any(n.startswith(example) for n in names), f"no notebook for {example}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_committed_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, (
                f"{path.name}: commit notebooks without outputs"
            )


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, kernel_env, tmp_path, monkeypatch):
    monkeypatch.setenv("JUPYTER_PATH", str(kernel_env))
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's inline backend
    nb = _execute(lambda: nbformat.read(path, as_version=4), tmp_path)
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    images = [o for c in nb.cells for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    assert images, f"{path.name} should draw at least one figure"
    if path.stem == "design_workflow":  # it saves into a temporary folder, not the working one
        assert not list(tmp_path.iterdir()), list(tmp_path.iterdir())
    if path.stem == "tour":
        # rich display: reports as HTML tables with pass/fail marks, gains, gamma, blocks
        pages = [o["data"]["text/html"] for c in nb.cells for o in c.get("outputs", [])
                 if "text/html" in o.get("data", {})]
        joined = "".join(pages)
        assert "&#10004; pass" in joined and "&#10008; fail" in joined
        assert "RobustPIGains" in joined and "Gamma, eq. (4)" in joined
        assert "InterconnectedSystem 'loop'" in joined


def test_interactive_sliders_drive_the_update(kernel_env, tmp_path, monkeypatch):
    """Moving a slider re-runs update() with the sliders' values (no browser needed)."""
    monkeypatch.setenv("JUPYTER_PATH", str(kernel_env))
    monkeypatch.delenv("MPLBACKEND", raising=False)
    probe = """
calls = []
_update = update


def update(**values):
    calls.append(values)
    return _update(**values, show=False)


sliders["kp"].value = 4.0
sliders["M2"].value = 1.5
assert [c["kp"] for c in calls] == [4.0, 4.0], calls
last = _update(**calls[-1], show=False)
assert calls[-1]["M2"] == 1.5 and not last["report"].ok  # (14b) fails at M2 = 1.5
print("slider calls:", calls)
"""

    def read():
        nb = nbformat.read(ROOT / "examples" / "tuning_interactive.ipynb", as_version=4)
        nb.cells.append(nbformat.v4.new_code_cell(probe))
        return nb

    nb = _execute(read, tmp_path)
    text = "".join(o.get("text", "") for o in nb.cells[-1].outputs)
    assert "slider calls:" in text and "'kp': 4.0" in text
