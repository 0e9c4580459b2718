"""``robustpi.design.load`` on tampered saved designs: a SpecError naming the key, always.

A saved design (``design.toml``) is a file a user may edit by hand or a disk may corrupt.
Every malformed table, and every malformed entry of the ``[checks]`` table (which the
loader compares with the checks run again), raises :class:`robustpi.design.SpecError`
naming the key; through the API (``load``) and through TOML on disk.
"""

from __future__ import annotations

import copy
import warnings
from typing import Any

import pytest

import robustpi.design as rd
from robustpi.design import DesignError, SpecError
from robustpi.design.tomlio import dumps

SHAPES: dict[str, Any] = {"string": "x", "integer": 5, "array": [1, 2], "boolean": True,
                          "float": 2.5, "array of tables": [{"name": 5}], "empty table": {}}


@pytest.fixture(scope="module")
def saved() -> dict[str, Any]:
    d = rd.design({"plant": {"kind": "first_order", "rho": "0.5*sin(t)"},
                   "requirements": {"rbar": 0.5, "ybar": 0.01},
                   "verify": {"t_final": 2.0, "n_points": 101}})
    d.verify(progress=False)
    data = d.to_dict()
    assert "verification" in data["checks"]
    return data


def _tampered(data: dict[str, Any], path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    out = copy.deepcopy(data)
    node = out
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return out


# (path in the saved dict, the key the error must name, shapes that are valid there)
PLACES = [
    (("checks",), "checks", {"empty table"}),
    (("checks", "ok"), "checks.ok", {"boolean"}),
    (("checks", "conditions"), "checks.conditions", set()),
    (("checks", "conditions", 0), "checks.conditions[0]", set()),
    (("checks", "conditions", 0, "name"), "checks.conditions[0].name", {"string"}),
    (("checks", "conditions", 0, "ok"), "checks.conditions[0].ok", {"boolean"}),
    (("checks", "conditions", 1, "lhs"), "checks.conditions[1].lhs", {"integer", "float"}),
    (("checks", "conditions", 1, "relation"), "checks.conditions[1].relation", {"string"}),
    (("checks", "verification"), "checks.verification", {"empty table"}),
    (("checks", "verification", "ok"), "checks.verification.ok", {"boolean"}),
    (("checks", "verification", "checks"), "checks.verification.checks", set()),
    (("checks", "verification", "values"), "checks.verification.values", {"empty table"}),
    (("gains",), "gains", set()),
    (("robustpi",), "robustpi", set()),
    (("spec",), "spec", {"empty table"}),
]


@pytest.mark.parametrize(("path", "key", "valid"), PLACES, ids=[p[1] for p in PLACES])
@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_every_malformed_table_raises_spec_error_naming_the_key(saved, path, key, valid,
                                                                shape):
    data = _tampered(saved, path, SHAPES[shape])
    if shape in valid:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", rd.DesignCheckWarning)
            try:
                rd.Design.from_dict(data)
            except DesignError:  # a valid file whose checks now say FAIL (strict off: a warning)
                pytest.fail("a DesignError without strict=True")
            except SpecError as err:  # valid here, refused deeper (e.g. an empty table)
                # a saved spec's errors name the spec's own keys (plant, ...), as a spec's
                assert err.key.startswith(key) or key == "spec", err
        return
    with pytest.raises(SpecError) as err:
        rd.Design.from_dict(data)
    assert err.value.key == key or err.value.key.startswith((f"{key}.", f"{key}[")), err.value


AUDIT = {'checks = "x"': (("checks",), "x"), "checks = 5": (("checks",), 5),
         "checks = [1, 2]": (("checks",), [1, 2]),
         "conditions = 5": (("checks", "conditions"), 5),
         'ok = "yes"': (("checks", "ok"), "yes")}


@pytest.mark.parametrize("case", sorted(AUDIT))
def test_the_audits_tampered_files_on_disk(saved, tmp_path, case):
    """The audit's reproducers, written to design.toml and read with load()."""
    path, value = AUDIT[case]
    file = tmp_path / "design.toml"
    file.write_text(dumps(_tampered(saved, path, value)), encoding="utf-8")
    assert case.replace(" ", "") in file.read_text().replace(" ", "")
    with pytest.raises(SpecError) as err:
        rd.load(file)
    assert err.value.key == ".".join(path), err.value


def test_untampered_design_round_trips(saved, tmp_path):
    path = tmp_path / "design.toml"
    path.write_text(dumps(saved), encoding="utf-8")
    d = rd.load(path, strict=True)
    assert d.check().ok
