"""Fuzz of the public API (issue 12, item 6, API half).

Every public callable (``robustpi.__all__`` and the ``__all__`` of every public module,
recursively) must be registered in tests/fuzz_registry.py. For each registered baseline
call, each fuzzed argument is replaced, one at a time, by the bad values of its domain's
families (NaN, +/-inf, 0, negative, numeric strings, bools, complex, None, wrong shapes,
huge and tiny sizes). The call must raise ValueError or TypeError whose message names the
argument: never another exception, never a silent result, never a hang (each call has a
time limit). Exceptions to this rule are in the registry, each with its reason: ``allowed``
(a normal return is correct there) and ``known`` (the library is wrong today; xfail
strict, so that the fix is noticed).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import signal
import types
import typing
import warnings
from contextlib import contextmanager

import fuzz_registry as reg  # tests/ is on sys.path
import numpy as np
import pytest

import robustpi as rp
from robustpi.paper import example1

TIME_LIMIT = 5.0
"""CPU seconds of this process per fuzzed call: a hang spins, and a loaded machine does not
make a legitimate call look like one (wall-clock time would)."""

NAN, INF = float("nan"), float("inf")
_SCALAR_JUNK = {
    "string": "3", "bool": True, "numpy bool": np.True_, "complex": 1 + 1j, "None": None,
    "wrong shape": [1.0, 2.0],
}
FAMILIES: dict[str, dict[str, object]] = {
    "finite": {"NaN": NAN, "+inf": INF, "-inf": -INF, **_SCALAR_JUNK},
    "nonnegative": {"NaN": NAN, "+inf": INF, "-inf": -INF, "negative": -1.0, **_SCALAR_JUNK},
    "positive": {"NaN": NAN, "+inf": INF, "-inf": -INF, "zero": 0.0, "negative": -1.0,
                 "tiny negative": -1e-300, **_SCALAR_JUNK},
    "count": {"zero": 0, "negative": -3, "fraction": 2.5, "NaN": NAN, "+inf": INF,
              "huge": 10**12, "string": "3", "bool": True, "complex": 1 + 1j, "None": None},
    "order": {"zero": 0, "negative": -1, "fraction": 1.5, "huge": 10**9, "string": "1",
              "bool": True, "None": None},
    "array": {"NaN": np.array([NAN, 1.0]), "+inf": np.array([INF, 1.0]),
              "-inf": np.array([-INF, 1.0]), "strings": np.array(["a", "b"]),
              "complex": np.array([1 + 1j, 2.0]), "None": None, "object": [object()]},
    "times": {"NaN": np.array([0.0, NAN, 1.0]), "+inf": np.array([0.0, 1.0, INF]),
              "decreasing": np.linspace(1.0, 0.0, 11), "strings": np.array(["a", "b"]),
              "complex": np.linspace(0, 1, 11) + 1j, "None": None,
              "wrong shape": np.zeros((2, 2, 2)), "empty": np.zeros(0)},
    "vector3": {"NaN": (1.0, NAN, 3.0), "+inf": (1.0, INF, 3.0), "negative": (-1.0, 3.0, 3.0),
                "zero": (0.0, 3.0, 3.0), "wrong shape": ((1.0, 3.0), (3.0, 1.0)),
                "strings": ("1", "3", "3"),
                "complex": (1.0, 3.0 + 1j, 3.0), "None": None, "bools": (True, True, True)},
    "callable": {"float": 1.0, "string": "f", "NaN": NAN},
    "gains": {"None": None, "float": 3.0, "string": "g", "dict": {"kp": 3.0}},
    "choice": {"unknown": "no-such-choice", "None": None, "number": 1.0, "bool": True},
    "name": {"empty": "", "None": None, "number": 1.0, "dotted": "a.b"},
    "label": {"empty": "", "None": None, "number": 1.0},
    "mapping": {"number": 1.0, "string": "a", "NaN value": {"a": NAN},
                "string value": {"a": "x"}, "complex value": {"a": 1j}},
    "uset": {"number": 1.0, "string": "a", "junk items": [1.0, 2.0]},
    "checks": {"number": 1.0, "junk items": [1.0]},
    "signals": {"number": 1.0, "not callables": [1.0], "empty": []},
    "bool": {"None": None, "string": "yes", "number": 2.0},
    "syslist": {"None": None, "number": 1.0, "string": "sys", "junk items": [1.0, "a"]},
    "system": {"None": None, "number": 1.0, "string": "sys"},
    "state1": {"NaN": NAN, "+inf": INF, "string": "x", "complex": 1j, "wrong shape": [1.0, 2.0]},
    "state2": {"NaN": [NAN, 0.0], "+inf": [INF, 0.0], "strings": ["a", "b"],
               "complex": [1j, 0.0], "wrong shape": [1.0, 2.0, 3.0], "None": None},
    "overrides": {"unknown key": {"ctrl.foo": 1.0}, "bare key": {"kp": 3.0},
                  "negative gain": {"ctrl.kp": -1.0}, "zero gain": {"ctrl.kp": 0.0},
                  "NaN gain": {"ctrl.kp": NAN}, "string gain": {"ctrl.kp": "3"},
                  "bool gain": {"ctrl.kp": True}, "complex gain": {"ctrl.kp": 1j},
                  "not a mapping": 3.0},
    "samples": {"negative gain": {"ctrl.kp": [-1.0, 3.0]}, "NaN": {"plant.a": [NAN, 0.1]},
                "unknown key": {"ctrl.foo": [1.0, 2.0]}, "2-D": {"plant.a": [[0.1, 0.2]]},
                "ragged": {"plant.a": [0.1, 0.2], "ctrl.kp": [3.0]},
                "strings": {"plant.a": ["a", "b"]}, "complex": {"plant.a": [1j, 0.1]},
                "not a mapping": 3.0},
    "share": {"NaN": NAN, "above one": 1.5, "negative": -0.1, "string": "1", "None": None},
}
FAMILIES.update(reg.FAMILIES(FAMILIES))  # the registry's own families (the second audit's)


class _Timeout(BaseException):
    """The fuzz's CPU-time alarm: a BaseException, as KeyboardInterrupt is, so that a broad
    ``except Exception`` in the code under test cannot swallow it and turn a hang into a
    silent result (or into another exception that the fuzz would report instead)."""


@contextmanager
def time_limit(seconds: float):
    def handler(signum, frame):
        raise _Timeout(f"no answer within {seconds} s of CPU")

    old = signal.signal(signal.SIGPROF, handler)
    signal.setitimer(signal.ITIMER_PROF, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.signal(signal.SIGPROF, old)


def test_the_time_limit_escapes_a_broad_except():
    """A hang inside ``try: ... except Exception:`` is still reported as a hang."""

    def spin_and_swallow() -> str:
        try:
            while True:
                pass
        except Exception:  # noqa: BLE001 - the broad except under test
            return "swallowed"

    with pytest.raises(_Timeout, match="no answer within 0.2 s"), time_limit(0.2):
        spin_and_swallow()


# -- discovering the public callables -----------------------------------------------------------
def _public_modules():
    yield rp
    for info in pkgutil.walk_packages(rp.__path__, "robustpi."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        if info.name.endswith("__main__"):
            continue
        yield importlib.import_module(info.name)


def public_callables() -> dict[str, object]:
    """Dotted name -> object for every callable in a public ``__all__`` (one name each)."""
    found: dict[int, str] = {}
    objs: dict[str, object] = {}

    def visit(mod, prefix):
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name)
            if inspect.ismodule(obj):
                if obj.__name__.startswith("robustpi") and obj.__name__ not in seen:
                    seen.add(obj.__name__)
                    visit(obj, obj.__name__ + ".")
                continue
            if not callable(obj) or isinstance(obj, types.GenericAlias | typing._GenericAlias):
                continue
            if id(obj) in found:
                continue
            found[id(obj)] = prefix + name
            objs[prefix + name] = obj

    seen: set[str] = set()
    for mod in _public_modules():
        if mod.__name__ not in seen:
            seen.add(mod.__name__)
            visit(mod, mod.__name__ + ".")
    return objs


def _aliases(path: str) -> set[str]:
    """Every public dotted name of the object registered under ``path``."""
    obj = reg.resolve(path)
    return {name for name, o in public_callables().items() if o is obj}


def test_every_public_callable_is_registered():
    """A new public function must get a fuzz entry (or an exemption with its reason)."""
    registered = set()
    for path in reg.REGISTRY:
        try:
            registered |= _aliases(path) | {path}
        except (ImportError, AttributeError):
            pytest.fail(f"registry entry {path!r} does not resolve")
    missing = sorted(set(public_callables()) - registered)
    assert not missing, "public callables missing from tests/fuzz_registry.py:\n" + "\n".join(
        missing)


# -- the fuzz ----------------------------------------------------------------------------------
def _cases():
    for path, entry in reg.REGISTRY.items():
        if isinstance(entry, reg.Exempt):
            continue
        for arg in entry.domains:
            marks = []
            if arg in entry.known:
                marks.append(pytest.mark.xfail(strict=True, reason=entry.known[arg]))
            yield pytest.param(path, arg, id=f"{path.removeprefix('robustpi.')}-{arg}",
                               marks=marks)


def _target(path, entry):
    return entry.target() if entry.target is not None else reg.resolve(path)


def _call_once(fn, kwargs):
    with warnings.catch_warnings(), time_limit(TIME_LIMIT):
        warnings.simplefilter("ignore")
        return fn(**kwargs)


def _call(fn, kwargs):
    """``fn(**kwargs)`` within :data:`TIME_LIMIT`, tried twice before it counts as a hang: the
    first call on a cold install compiles numba kernels (once, then cached); a hang hangs again."""
    try:
        return _call_once(fn, kwargs)
    except _Timeout:
        return _call_once(fn, kwargs)


def _short(value) -> str:
    text = repr(value)
    return text if len(text) < 40 else text[:37] + "..."


def _defaults_to_none(fn, arg: str) -> bool:
    try:
        par = inspect.signature(fn).parameters.get(arg)
    except (TypeError, ValueError):
        return False
    return par is not None and par.default is None


def fuzz_one(path: str, arg: str) -> tuple[int, list[str]]:
    """All bad values for one argument; returns (calls made, problems)."""
    entry = reg.REGISTRY[path]
    problems, calls = [], 0
    none_ok = _defaults_to_none(_target(path, entry), arg)
    for family, bad in FAMILIES[entry.domains[arg]].items():
        if (arg, family) in entry.allowed or (none_ok and family == "None"):
            continue  # None is the documented default of this argument
        kwargs = entry.kwargs() | {arg: bad}
        calls += 1
        try:
            _call(_target(path, entry), kwargs)
        except (ValueError, TypeError) as err:
            if not any(name in str(err) for name in (arg, *entry.names.get(arg, ()))):
                problems.append(f"{arg}={_short(bad)} ({family}): {type(err).__name__} "
                                f"does not name {arg!r}: {err}")
        except _Timeout as err:
            problems.append(f"{arg}={_short(bad)} ({family}): hang, {err}")
        except Exception as err:  # noqa: BLE001 - any other exception is the finding
            problems.append(f"{arg}={_short(bad)} ({family}): {type(err).__name__}: {err}")
        else:
            problems.append(f"{arg}={_short(bad)} ({family}): accepted silently")
    return calls, problems


def test_baselines_are_valid():
    """Each baseline call itself succeeds (else the fuzz would test nothing)."""
    bad = []
    for path, entry in reg.REGISTRY.items():
        if isinstance(entry, reg.Fuzz):
            try:
                _call(_target(path, entry), entry.kwargs())
            except _Timeout as err:
                bad.append(f"{path}: hang, {err}")
            except Exception as err:  # noqa: BLE001
                bad.append(f"{path}: {type(err).__name__}: {err}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize(("path", "arg"), list(_cases()))
def test_bad_argument_raises_a_named_error(path, arg):
    calls, problems = fuzz_one(path, arg)
    assert calls > 0
    assert not problems, f"{path}:\n" + "\n".join(problems)


# -- the list of silent conversions, each checked directly -----------------------------
_G = example1.GAINS


def _uset(p: int) -> rp.UncertainSet:
    return rp.UncertainSet([rp.UncertainReal(1.0, plusminus=0.5, name=f"p{i}") for i in range(p)])


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: rp.UncertainReal(1e308, plusminus=1e308), "plusminus"),
        (lambda: rp.UncertainReal(-1e308, range=(-np.inf, 0.0)), "range"),
        (lambda: rp.UncertainReal(1e308, percent=100.0), "percent"),
        (lambda: _uset(6).grid(1000), "size budget"),
        (lambda: _uset(40).vertices(), "size budget"),
        (lambda: _uset(2).sample(2.5), "'nsamples'"),
        (lambda: _uset(2).sample(np.True_), "'nsamples'"),
        (lambda: _uset(2).sample(10**9), "size budget"),
        (lambda: _uset(2).grid(1), "'npoints'"),
        (lambda: rp.metrics.observed_bound(np.linspace(0, 1, 3), np.array([1j, 0, 0])), "'s'"),
        (lambda: rp.tuning.Check("c", np.nan, 1.0), "lhs"),
        (lambda: rp.tuning.Check("c", "3", 1.0), "lhs"),
        (lambda: rp.tuning.Check("c", 1.0, 0.0, "=>"), "relation"),
        (lambda: rp.tuning.Report("r", [1.0]), "checks"),
        # "cascade_pi accepts a non-Hurwitz lambda": fixed there, and the baselines on the
        # same surfaces (sigma = x_n + lam.q with unstable zero dynamics) refuse it too
        (lambda: rp.controllers.cascade_pi(_G, (1.0, 0.1, 0.1), rho_l=(1.0, 0.1)), "Hurwitz"),
        (lambda: rp.controllers.sign_smc(2.0, variable="cascade", lam=(1.0, 0.1, 0.1)),
         "lam is not Hurwitz"),
        (lambda: rp.controllers.super_twisting(2.0, 1.5, variable="chain", lam=(1.0, 0.1, 0.1)),
         "lam is not Hurwitz"),
    ],
)
def test_known_silent_conversions_now_raise(call, match):
    """The issue's examples in modules owned here: each raises ValueError naming the cause."""
    with time_limit(TIME_LIMIT), pytest.raises(ValueError, match=match):
        call()


def test_sizes_within_budget_still_work():
    """The budget refuses only what cannot fit: 20 parameters' vertices, a 4^6 grid."""
    assert len(_uset(20).vertices()["p0"]) == 2**20
    assert len(_uset(6).grid(4)["p5"]) == 4**6
    assert len(_uset(2).sample(0)["p0"]) == 0
    assert rp.tuning.Check("c", np.inf, 1.0).ok
