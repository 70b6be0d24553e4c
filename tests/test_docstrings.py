"""Every public callable documents exactly the parameters of its signature.

In the spirit of python-control's ``control/tests/docstrings_test.py``: the public API is
what the package, each subpackage and each public module export in ``__all__``. For every
function, every class (its ``__init__`` parameters, documented in the class docstring)
and every public method defined in an exported class, the numpydoc ``Parameters`` (and
``Other Parameters``) must name each parameter of the signature, and name nothing else.
``self``, ``cls`` and parameters starting with ``_`` are exempt; ``*args`` and
``**kwargs`` are exempt only when the docstring lists them (saying where they go). The
fields of a dataclass may be documented under ``Attributes`` instead, since they are its
``__init__`` parameters.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import types
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import numpydoc.docscrape as npd
import pytest

import lqgfourier as lf

SUBPACKAGES = (
    "analysis",
    "atmosphere",
    "cli",
    "core",
    "eof",
    "evaluation",
    "experiments",
    "io",
    "kalman",
    "pfc",
    "plotting",
    "predictors",
    "reporting",
    "telemetry",
    "transforms",
)


def _public_modules() -> Iterator[types.ModuleType]:
    """The package, its subpackages and every public module under them."""
    yield lf
    for name in SUBPACKAGES:
        yield importlib.import_module(f"lqgfourier.{name}")
    for info in pkgutil.walk_packages(lf.__path__, prefix="lqgfourier."):
        parts = info.name.split(".")[1:]
        if any(part.startswith("_") for part in parts):  # __main__, _compat, private
            continue
        yield importlib.import_module(info.name)


def _is_ours(obj: Any) -> bool:
    return getattr(obj, "__module__", "").startswith("lqgfourier")


def _methods(cls: type) -> Iterator[tuple[str, Callable[..., Any]]]:
    """Public methods defined in ``cls`` itself (inherited ones are checked where defined)."""
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(member, staticmethod | classmethod):
            yield name, getattr(cls, name)
        elif inspect.isfunction(member):
            yield name, member


def _defines_init(cls: type) -> bool:
    """Whether the package defines how ``cls`` is constructed (not a Protocol's stub)."""
    for base in cls.__mro__:
        if not _is_ours(base):
            continue
        for name in ("__init__", "__new__"):
            if _is_ours(vars(base).get(name)):
                return True
    return False


def _public_callables() -> dict[str, tuple[Callable[..., Any], str]]:
    """``{qualified name: (callable, kind)}``; kind is ``function``, ``class`` or ``method``."""
    found: dict[str, tuple[Callable[..., Any], str]] = {}
    for module in _public_modules():
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if not _is_ours(obj):
                continue
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            qualname = f"{obj.__module__}.{obj.__qualname__}"
            if inspect.isfunction(obj):
                found.setdefault(qualname, (obj, "function"))
            elif inspect.isclass(obj):
                if _defines_init(obj):
                    found.setdefault(qualname, (obj, "class"))
                for method_name, method in _methods(obj):
                    found.setdefault(f"{qualname}.{method_name}", (method, "method"))
    return dict(sorted(found.items()))


CALLABLES = _public_callables()


def _documented(section: list[npd.Parameter]) -> set[str]:
    names: set[str] = set()
    for entry in section:
        for name in entry.name.split(","):
            names.add(name.strip().lstrip("*"))
    return names - {""}


def _problems(obj: Callable[..., Any], kind: str) -> list[str]:
    docstring = inspect.getdoc(obj)
    if not docstring:
        return ["no docstring"]
    with warnings.catch_warnings():
        # numpydoc warns about unknown sections; the docs build (-W) reports those.
        warnings.simplefilter("ignore")
        doc = npd.NumpyDocString(docstring)
    documented = _documented(doc["Parameters"]) | _documented(doc["Other Parameters"])
    fields = (
        _documented(doc["Attributes"])
        if kind == "class" and dataclasses.is_dataclass(obj)
        else set()
    )
    signature = inspect.signature(obj)
    problems = []
    for name, parameter in signature.parameters.items():
        if name in {"self", "cls"} or name.startswith("_"):
            continue
        if name in documented or name in fields:
            continue
        stars = {inspect.Parameter.VAR_POSITIONAL: "*", inspect.Parameter.VAR_KEYWORD: "**"}
        problems.append(f"parameter {stars.get(parameter.kind, '')}{name} is not documented")
    accepted = {name for name in signature.parameters if name not in {"self", "cls"}}
    problems.extend(
        f"documents {name}, which is not a parameter" for name in sorted(documented - accepted)
    )
    return problems


@pytest.mark.parametrize("qualname", list(CALLABLES))
def test_parameters_documented(qualname: str):
    obj, kind = CALLABLES[qualname]
    problems = _problems(obj, kind)
    assert not problems, f"{qualname} ({kind}): " + "; ".join(problems)


def test_the_api_is_found():
    # The walk must reach the front door, the subpackages' and modules' exports and the
    # methods and constructors of classes.
    found = {id(obj) for obj, _ in CALLABLES.values()}
    for obj in (
        lf.replay,
        lf.PFC,
        lf.Screens,
        lf.Screens.split,
        lf.transforms.decompose,
        lf.kalman.FilterRun.advance,
        lf.eof.CvxpyRidge.solve,
    ):
        assert id(obj) in found, obj


# -- the checker itself --------------------------------------------------------------------
def _undocumented(x, y, **options):
    """Add.

    Parameters
    ----------
    x : float
        A number.
    z : float
        Not a parameter.
    """


def _documented_options(x, **options):
    """Add.

    Parameters
    ----------
    x : float
        A number.
    **options
        Passed to :func:`print`.
    """


@dataclasses.dataclass
class _Record:
    """A record.

    Attributes
    ----------
    a : int
        Documented as an attribute.
    """

    a: int
    b: int = 0


def test_the_checker_finds_each_kind_of_offence():
    assert _problems(_undocumented, "function") == [
        "parameter y is not documented",
        "parameter **options is not documented",
        "documents z, which is not a parameter",
    ]
    assert _problems(_documented_options, "function") == []
    assert _problems(_Record, "class") == ["parameter b is not documented"]
    assert _problems(lambda x: x, "function") == ["no docstring"]
