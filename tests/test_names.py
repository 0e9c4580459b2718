"""One word per concept across the public API (docs/guide/blocks.rst, "Names").

``rng`` is the randomness (never ``seed``, but for the two records that hold the integer a
file or a pure noise function needs); ``n`` is only a system order (counts are ``nsamples``,
``ntimes``, ``npoints``); the simulation step is ``step`` (never ``dt`` or ``h``).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import robustpi as rp

#: The callables whose ``n`` is the order of a system (the chain order n of Sec. 3.2).
ORDER_N = {
    "robustpi.plants.chain", "robustpi.tuning.design_chain", "robustpi.tuning.design_lambdas",
    "robustpi.tuning.ChainDesign", "robustpi.tuning.chain.level_bounds",
    "robustpi.controllers.surfaces.chain_states", "robustpi.controllers.surfaces.reference_names",
    "robustpi.design.PlantSpec", "robustpi.design.Requirements.levels",
    "robustpi.design.kinds.PlantKind.names",
}
#: Records that keep the integer seed itself (a spec file's [verify] seed; the noise record,
#: whose noise is a pure function of the seed, the sample index and the input).
SEED_FIELDS = {"robustpi.design.VerifySpec", "robustpi.digital.Measurement"}


def _public() -> dict[str, object]:
    mods = [rp] + [importlib.import_module(i.name)
                   for i in pkgutil.walk_packages(rp.__path__, "robustpi.")
                   if not any(p.startswith("_") for p in i.name.split(".")) and "cli" not in i.name]
    out: dict[str, object] = {}
    for mod in mods:
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name)
            if inspect.ismodule(obj) or not callable(obj):
                continue
            out.setdefault(f"{mod.__name__}.{name}", obj)
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if not attr.startswith("_") and callable(member):
                        out.setdefault(f"{mod.__name__}.{name}.{attr}", member)
    return out


def _resolve(path: str) -> object:
    head, _, attr = path.rpartition(".")
    try:
        return getattr(importlib.import_module(head), attr)
    except ImportError:
        return getattr(_resolve(head), attr)


def _offenders(names: set[str], allowed: set[str]) -> list[str]:
    """Public callables with a parameter in ``names``, but for those in ``allowed``."""
    ok = {id(_resolve(path)) for path in allowed}
    bad = set()
    for path, obj in _public().items():
        try:
            sig = inspect.signature(obj)
        except (TypeError, ValueError):
            continue
        if id(obj) not in ok and names & set(sig.parameters):
            bad.add(path)
    return sorted(bad)


def test_randomness_is_rng():
    bad = _offenders({"seed"}, SEED_FIELDS)
    assert not bad, f"take rng= (an int or a numpy Generator), not seed=: {bad}"


def test_n_is_only_a_system_order():
    bad = _offenders({"n"}, ORDER_N)
    assert not bad, f"n is the system order; a count is nsamples/ntimes/npoints: {bad}"
    assert not _offenders({"n_samples", "n_times", "nsample"}, set())


def test_the_step_is_step():
    bad = _offenders({"dt", "h"}, set())
    assert not bad, f"the simulation step is step=: {bad}"
