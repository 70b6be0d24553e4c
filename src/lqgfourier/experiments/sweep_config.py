"""Sweep configurations (TOML): a base run, predictors and the swept parameters.

A sweep config has four tables::

    [base]                      # RunSpec fields shared by every run (atmosphere required)
    atmosphere = "single-14"
    n_train = 3000

    [predictors.eof_local]      # one table per predictor; "class" names a registry entry
    class = "eof"
    local_radius = 2

    [sweep]                     # lists; every combination runs ("grid", the default) ...
    noise_nm = [0, 2, 5]
    "eof_local.alpha" = [0.1, 1.0]   # a hyperparameter: "NAME.OPTION"
    # mode = "zip"              # ... or the i-th values of every list together

    [output]                    # all optional
    dir = "runs/noise"          # where the CLI writes sweep.csv and the plots
    plot_x = ["noise_nm"]       # x axes of the plots (default: the swept keys but seed)
    metric = "wfe_mean_nm"      # y of the plots: one of lqgfourier.experiments.METRICS
    logx = false
    logy = true
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .spec import METRICS, RunSpec

__all__ = ["SweepConfig", "load_sweep_config", "sweep_config_from_dict"]


_TABLES = ("base", "predictors", "sweep", "output")


_SPEC_FIELDS = tuple(f.name for f in dataclasses.fields(RunSpec) if f.name != "predictors")


_OUTPUT_KEYS = {"dir": str, "plot_x": (str, list), "metric": str, "logx": bool, "logy": bool}


_MODES = ("grid", "zip")


@dataclass(frozen=True)
class SweepConfig:
    """A validated sweep: the tables of the TOML file and the runs they expand into.

    Attributes
    ----------
    source : str
        Where the config came from (the file path), quoted in errors.
    base : dict
        ``[base]``: RunSpec fields shared by every run.
    predictors : dict
        ``[predictors.NAME]`` tables.
    sweep : dict of str to tuple
        ``[sweep]`` lists, by key (a RunSpec field or ``"NAME.OPTION"``).
    mode : {"grid", "zip"}
        Every combination of the lists, or their i-th values together.
    output : dict
        ``[output]`` options.
    specs : tuple of RunSpec
        The runs, in order, duplicates removed.
    """

    source: str
    base: dict[str, Any]
    predictors: dict[str, dict[str, Any]]
    sweep: dict[str, tuple[Any, ...]]
    mode: str
    output: dict[str, Any]
    specs: tuple[RunSpec, ...]

    @property
    def swept(self) -> tuple[str, ...]:
        """The swept keys, in the file's order."""
        return tuple(self.sweep)

    @property
    def plot_x(self) -> tuple[str, ...]:
        """x axes of the plots: ``[output] plot_x``, or the keys swept over several values
        except ``seed`` (whose runs are averaged).
        """
        chosen = self.output.get("plot_x")
        if chosen is not None:
            return (chosen,) if isinstance(chosen, str) else tuple(chosen)
        return tuple(
            k for k, v in self.sweep.items() if k != "seed" and len(set(map(repr, v))) > 1
        )


def _fail(source: str, where: str, message: str) -> ValueError:
    return ValueError(f"{source}: {where}: {' '.join(str(message).split())}")


def load_sweep_config(path: str | os.PathLike[str]) -> SweepConfig:
    """Read and validate a sweep config (TOML).

    Parameters
    ----------
    path : path
        The TOML file (format in the module docstring of
        :mod:`lqgfourier.experiments.sweep_config`).

    Returns
    -------
    SweepConfig

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        With one line naming the file, the table and key, and the fix: invalid TOML, an
        unknown table or key, a wrong type, a missing ``[base] atmosphere`` or
        ``[predictors]``, an unknown profile or predictor, a lag outside 1..5, lists of
        different lengths in ``zip`` mode.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from lqgfourier.experiments import load_sweep_config
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "lag.toml"
    >>> _ = path.write_text('[base]\\natmosphere = "single-14"\\n[predictors.leaky]\\n'
    ...                     'gain = 0.5\\n[sweep]\\nlag = [1, 2, 3]\\n')
    >>> [spec.lag for spec in load_sweep_config(path).specs]
    [1, 2, 3]
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a folder, not a sweep config (a TOML file)")
    if not path.is_file():
        raise FileNotFoundError(f"no such sweep config: {path}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as error:
        raise _fail(str(path), "not valid TOML", str(error)) from None
    except UnicodeDecodeError:
        raise _fail(str(path), "not valid TOML", "the file is not UTF-8 text") from None
    return sweep_config_from_dict(data, source=str(path))


def sweep_config_from_dict(data: Mapping[str, Any], *, source: str = "<config>") -> SweepConfig:
    """Validate a sweep config given as nested dicts (the parsed TOML).

    Parameters
    ----------
    data : mapping
        Tables ``base``, ``predictors``, ``sweep`` and ``output`` (see the module
        docstring).
    source : str, optional
        Name quoted in error messages.

    Returns
    -------
    SweepConfig

    Raises
    ------
    ValueError
        As :func:`load_sweep_config`, with ``source`` in place of the file name.

    Examples
    --------
    >>> from lqgfourier.experiments import sweep_config_from_dict
    >>> config = sweep_config_from_dict({
    ...     "base": {"atmosphere": "single-14", "n": 16, "n_train": 300, "n_test": 200},
    ...     "predictors": {"leaky": {"gain": 0.5}},
    ...     "sweep": {"lag": [1, 2], "leaky.gain": [0.3, 0.6]},
    ... })
    >>> len(config.specs), [(s.lag, s.predictors["leaky"]["gain"]) for s in config.specs]
    (4, [(1, 0.3), (1, 0.6), (2, 0.3), (2, 0.6)])
    >>> sweep_config_from_dict({"base": {"atmosphere": "single-14", "lag": 9},
    ...                         "predictors": {"leaky": {}}})
    Traceback (most recent call last):
    ...
    ValueError: <config>: [base] lag: lag must be from 1 to 5, got 9
    """
    if not isinstance(data, Mapping):
        raise _fail(source, "config", f"expected tables, got {type(data).__name__}")
    for table in data:
        if table not in _TABLES:
            raise _fail(
                source,
                f"[{table}]",
                f"unknown table; a sweep config has [{'], ['.join(_TABLES)}]",
            )
    for table in _TABLES:
        if table in data and not isinstance(data[table], Mapping):
            raise _fail(source, f"[{table}]", f"must be a table, got {data[table]!r}")

    base = dict(data.get("base", {}))
    for key in base:
        if key == "predictors":
            raise _fail(source, "[base] predictors", "give predictors as [predictors.NAME] tables")
        if key not in _SPEC_FIELDS:
            raise _fail(
                source, f"[base] {key}", f"unknown key; valid keys: {', '.join(_SPEC_FIELDS)}"
            )
    if "atmosphere" not in base:
        raise _fail(
            source,
            "[base] atmosphere",
            'missing; name a profile (e.g. atmosphere = "single-14") or give layers',
        )

    predictors = {
        name: dict(p) if isinstance(p, Mapping) else p
        for name, p in data.get("predictors", {}).items()
    }
    if not predictors:
        raise _fail(
            source,
            "[predictors]",
            "missing; add at least one table such as [predictors.eof] (it may be empty)",
        )
    for name, params in predictors.items():
        if not isinstance(params, Mapping):
            raise _fail(source, f"[predictors.{name}]", f"must be a table, got {params!r}")

    raw_sweep = dict(data.get("sweep", {}))
    mode = raw_sweep.pop("mode", "grid")
    if mode not in _MODES:
        raise _fail(source, "[sweep] mode", f"must be 'grid' or 'zip', got {mode!r}")
    sweep: dict[str, tuple[Any, ...]] = {}
    for key, values in raw_sweep.items():
        name, dot, option = key.partition(".")
        if dot:
            if name not in predictors or not option:
                raise _fail(
                    source,
                    f"[sweep] {key}",
                    f"names predictor {name!r}, which has no [predictors.{name}] table"
                    if name not in predictors
                    else "a hyperparameter key looks like NAME.OPTION, e.g. eof.alpha",
                )
        elif key == "predictors" or key not in _SPEC_FIELDS:
            raise _fail(
                source,
                f"[sweep] {key}",
                f"unknown key; sweep RunSpec fields ({', '.join(_SPEC_FIELDS)}) or "
                "predictor hyperparameters as NAME.OPTION",
            )
        if not isinstance(values, list) or not values:
            raise _fail(
                source,
                f"[sweep] {key}",
                f"must be a non-empty list of values, e.g. {key} = [1, 2, 3], got {values!r}",
            )
        sweep[key] = tuple(values)

    output = dict(data.get("output", {}))
    for key, value in output.items():
        if key not in _OUTPUT_KEYS:
            raise _fail(
                source, f"[output] {key}", f"unknown key; valid keys: {', '.join(_OUTPUT_KEYS)}"
            )
        if not isinstance(value, _OUTPUT_KEYS[key]):  # type: ignore[arg-type]
            raise _fail(source, f"[output] {key}", f"wrong type {type(value).__name__}: {value!r}")
    metric = output.get("metric", "wfe_mean_nm")
    if metric not in METRICS:
        raise _fail(
            source, "[output] metric", f"must be one of {', '.join(METRICS)}, got {metric!r}"
        )
    plot_x = output.get("plot_x")
    for x in [plot_x] if isinstance(plot_x, str) else plot_x or []:
        if x not in sweep:
            raise _fail(
                source,
                "[output] plot_x",
                f"{x!r} is not a swept key; choose among {', '.join(sweep) or '(none)'}",
            )

    try:
        template = _spec(base, predictors, {})
    except ValueError as error:
        raise _fail(source, _where(error, base, "[base]", "[predictors]"), str(error)) from None
    for key, values in sweep.items():
        for value in values:
            try:
                _spec(base, predictors, {key: value})
            except ValueError as error:
                raise _fail(source, f"[sweep] {key} = {value!r}", str(error)) from None
    if mode == "zip":
        lengths = {key: len(v) for key, v in sweep.items()}
        if len(set(lengths.values())) > 1:
            raise _fail(
                source,
                "[sweep] mode = 'zip'",
                f"every list needs the same length, got {lengths}; use mode = 'grid' for "
                "every combination",
            )
        combos: Iterable[tuple[Any, ...]] = zip(*sweep.values(), strict=True)
    else:
        combos = itertools.product(*sweep.values())
    specs: dict[str, RunSpec] = {}
    for combo in combos:
        changes = dict(zip(sweep, combo, strict=True))
        try:
            spec = _spec(base, predictors, changes)
        except ValueError as error:
            raise _fail(source, f"[sweep] run {changes}", str(error)) from None
        specs.setdefault(spec.key, spec)
    if not sweep:
        specs = {template.key: template}
    return SweepConfig(
        source=source,
        base=base,
        predictors=predictors,
        sweep=sweep,
        mode=mode,
        output=output,
        specs=tuple(specs.values()),
    )


def _where(error: ValueError, base: Mapping[str, Any], *tables: str) -> str:
    """The table and key a RunSpec error is about (its message starts with the field)."""
    text = str(error)
    for key in base:
        if text.startswith(f"{key} "):
            return f"{tables[0]} {key}"
    if "predictor" in text:
        return tables[1]
    return tables[0]


def _spec(
    base: Mapping[str, Any],
    predictors: Mapping[str, Mapping[str, Any]],
    changes: Mapping[str, Any],
) -> RunSpec:
    fields = dict(base)
    params = {name: dict(p) for name, p in predictors.items()}
    for key, value in changes.items():
        name, dot, option = key.partition(".")
        if dot:
            params[name][option] = value
        else:
            fields[key] = value
    return RunSpec(**fields, predictors=params)
