"""Sphinx configuration for the lqgfourier documentation.

Build offline with warnings as errors, as CI does::

    LQGFOURIER_DOCS_OFFLINE=1 MPLBACKEND=Agg \
        python -m sphinx -W --keep-going -b html docs docs/_build/html

The API reference is complete by construction: every public module of the package gets a
page from ``_templates/autosummary/module.rst`` with every name of its ``__all__``, each
object documented once (at the top level if :mod:`lqgfourier` re-exports it, else in the
module that defines it) and linked from the other pages. :func:`_check_api` makes the
build fail (a warning, an error under ``-W``) when a public module or a top-level name is
missing from ``api.rst``, so a new module or name cannot go undocumented.
"""

from __future__ import annotations

import ast
import importlib
import os
import pkgutil
import re
import types
import warnings
from pathlib import Path
from typing import Any

import matplotlib

import lqgfourier

matplotlib.use("Agg")

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

project = "lqgfourier"
author = "lqgfourier developers"
copyright = "2026, lqgfourier developers"
release = lqgfourier.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "sphinx.ext.intersphinx",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]

autosummary_generate = True
# numpydoc gives the citations of each docstring's References section unique labels; a
# reference listed but not cited in the text then draws "Citation ... is not referenced".
# That is cosmetic, so it is silenced; a citation that is cited but defined nowhere
# ("citation not found") still fails the build. Citations that docstrings share without
# defining them locally are defined once, globally, in docs/references.rst.
suppress_warnings = ["ref.citation"]
# No "inherited-members" default: autodoc would let it override the option of the
# predictor classes' pages (_templates/autosummary/class.rst), whose default is off anyway.
autodoc_default_options = {"members": True}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False


# -- the API reference ---------------------------------------------------------------------
def _public_modules() -> dict[str, types.ModuleType]:
    """Every public package and module of lqgfourier (no ``_`` name, no ``__main__``)."""
    modules = {}
    for info in pkgutil.walk_packages(lqgfourier.__path__, "lqgfourier."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue  # _compat (the deprecated aliases) and the __main__ modules
        modules[info.name] = importlib.import_module(info.name)
    return modules


# Every public module gets a page (its docstring and every name of its __all__), and
# _check_api fails the build when docs/api.rst does not list one.
API_MODULES = _public_modules()


def _assigns(module: types.ModuleType, item: str) -> bool:
    """Whether ``module``'s source assigns ``item`` at its top level (constants, aliases)."""
    tree = ast.parse(Path(module.__file__ or "").read_text())
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
        if any(isinstance(t, ast.Name) and t.id == item for t in targets):
            return True
    return False


def _home(item: str, value: object, exporters: list[str]) -> str:
    """The one module whose page documents ``value``, among those exporting it."""
    defining = getattr(value, "__module__", None)
    if defining in exporters:
        return defining
    assigning = [name for name in exporters if _assigns(API_MODULES[name], item)]
    return (assigning or sorted(exporters, key=len))[-1]


def _api_context() -> dict[str, Any]:
    """Per module: the names documented on its page, and links to those documented elsewhere.

    Every object is documented once: under its top-level name if ``lqgfourier`` exports
    it, else on the page of the module that defines it (``ModeLike`` on
    ``lqgfourier.predictors.base``, not also on ``lqgfourier.predictors``), so that
    cross-references and type hints never find two targets.
    """
    exporters: dict[tuple[str, int], list[str]] = {}
    for name, module in API_MODULES.items():
        for item in getattr(module, "__all__", []):
            exporters.setdefault((item, id(getattr(module, item))), []).append(name)
    own: dict[str, list[str]] = {}
    links: dict[str, list[tuple[str, str]]] = {}
    for name, module in API_MODULES.items():
        own[name], links[name] = [], []
        for item in getattr(module, "__all__", []):
            value = getattr(module, item)
            if isinstance(value, types.ModuleType):
                continue  # submodules have their own pages
            if item in lqgfourier.__all__ and getattr(lqgfourier, item) is value:
                links[name].append((item, f"lqgfourier.{item}"))
                continue
            home = _home(item, value, exporters[item, id(value)])
            if home == name:
                own[name].append(item)
            else:
                links[name].append((item, f"{home}.{item}"))
    # The predictors' public methods live on the BasePredictor template: their pages
    # document them too, so that ``lf.PFC.fit`` and ``lf.EOF.step`` have a target.
    inherited = [
        f"lqgfourier.{item}"
        for item in lqgfourier.__all__
        if isinstance(value := getattr(lqgfourier, item), type)
        and issubclass(value, lqgfourier.BasePredictor)
        and value is not lqgfourier.BasePredictor
    ]
    for name, items in own.items():
        for item in items:
            value = getattr(API_MODULES[name], item)
            if isinstance(value, type) and issubclass(value, lqgfourier.BasePredictor):
                inherited.append(f"{name}.{item}")
    return {"api_own": own, "api_links": links, "api_inherited": inherited}


autosummary_context = _api_context()


def _check_api(app: object) -> None:
    """Warn (an error under -W) about public names that docs/api.rst does not cover."""
    from sphinx.util import logging

    logger = logging.getLogger("lqgfourier.api")
    text = (HERE / "api.rst").read_text()
    listed = set(re.findall(r"^\s{3}([A-Za-z_][\w.]*)\s*$", text, flags=re.MULTILINE))
    for item in lqgfourier.__all__:
        value = getattr(lqgfourier, item)
        if isinstance(value, types.ModuleType):
            continue  # checked with the other modules below
        if item not in listed:
            logger.warning(f"docs/api.rst: top-level name lqgfourier.{item} is not listed")
    # autosummary resolves "pkg.mod" to the attribute of pkg first, so a module that its
    # package shadows with a function of the same name could not have its page here;
    # tests/test_architecture.py forbids such names.
    for name in API_MODULES:
        if name.removeprefix("lqgfourier.") not in listed:
            logger.warning(f"docs/api.rst: module {name} is not listed")


# -- Getting started: the README's two commands, verbatim -----------------------------------
def _check_readme_commands(app: object) -> None:
    """The Getting started page includes README.md's command blocks by line: check them."""
    from sphinx.util import logging

    logger = logging.getLogger("lqgfourier.readme")
    readme = (ROOT / "README.md").read_text()
    for marker in ("main-command", "test-command"):
        block = re.search(rf"<!-- {marker} -->\n(.*?)<!-- /{marker} -->", readme, re.DOTALL)
        lines = block.group(1).strip().splitlines() if block else []
        if len(lines) != 3 or lines[0] != "```bash" or lines[2] != "```":
            logger.warning(
                f"README.md: the {marker} block is not one command in a ```bash fence; "
                "docs/getting_started.rst includes its second line"
            )


def _instance_docstring(
    app: object, what: str, name: str, obj: object, options: object, lines: list[str]
) -> None:
    """A module constant without a docstring of its own: say what it is instead of
    repeating its class's docstring (``cli.battle.COMMAND`` is a ``Subcommand``)."""
    cls = type(obj)
    if (
        what == "data"
        and cls.__module__.startswith("lqgfourier.")
        and cls.__doc__
        and getattr(obj, "__doc__", None) == cls.__doc__
    ):
        lines[:] = [f"A :class:`~{cls.__module__}.{cls.__qualname__}`."]


def setup(app: object) -> None:
    # Before numpydoc (priority 500), which would otherwise parse the class's docstring.
    app.connect("autodoc-process-docstring", _instance_docstring, priority=400)  # type: ignore[attr-defined]
    app.connect("builder-inited", _check_api)  # type: ignore[attr-defined]
    app.connect("builder-inited", _check_readme_commands)  # type: ignore[attr-defined]


# intersphinx fetches inventories over the network: without it (CI, this machine) the
# build would warn and -W would fail, so the mapping is dropped offline.
if os.environ.get("LQGFOURIER_DOCS_OFFLINE") == "1":
    intersphinx_mapping: dict[str, tuple[str, None]] = {}
else:
    intersphinx_mapping = {
        "python": ("https://docs.python.org/3", None),
        "numpy": ("https://numpy.org/doc/stable", None),
        "scipy": ("https://docs.scipy.org/doc/scipy", None),
        "control": ("https://python-control.readthedocs.io/en/latest", None),
    }

sphinx_gallery_conf = {
    "examples_dirs": "../examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "within_subsection_order": "FileNameSortKey",
}

templates_path = ["_templates"]
exclude_patterns = [
    "_build",
    "_scripts",
    "_generated",  # included by pages (tables and output measured by docs/_scripts)
    "auto_examples/*.ipynb",
    "auto_examples/*.py",
    "**.codeobj.json",
]

html_theme = "pydata_sphinx_theme"
html_title = "lqgfourier"
html_static_path = ["_static"]
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}

# Matplotlib's Agg backend warns when examples call plt.show(); that is expected.
warnings.filterwarnings("ignore", category=UserWarning, message=".*non-GUI backend.*")
