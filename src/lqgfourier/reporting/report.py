"""A small report writer: Markdown with PNG figures beside it, and one self-contained HTML.

:class:`Report` collects headings, Markdown text, tables, figures, files (e.g. a GIF) and
the run's parameters, then :meth:`Report.write` produces

- ``report.md`` -- the Markdown, figures and files linked by relative paths;
- ``report.html`` -- the same content converted to HTML by markdown-it-py
  (:func:`markdown_to_html`), with every figure and file embedded as a base64 ``data:``
  URI, so the one file shows everything offline;
- ``parameters.json`` -- when :meth:`Report.add_parameters` was called: the parameters,
  package versions and command line, machine-readable for a rerun.

Nothing is lost on a crash: with ``out_dir`` given to the constructor, each figure or file
is written to that folder as soon as it is added, and every file is written atomically
(:func:`lqgfourier.io.atomic_write_text`), so a reader never sees half a report.
"""

from __future__ import annotations

import base64
import html
import json
import mimetypes
import os
import platform
import re
import shlex
import shutil
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from markdown_it import MarkdownIt
from markdown_it.rules_core import StateCore

from ..io.atomic import _atomic_handle, atomic_write_json, atomic_write_text
from ..plotting.figures import figure_png
from .provenance import DEFAULT_PACKAGES, package_versions

__all__ = ["Report", "ReportPaths", "markdown_to_html"]


_RESERVED = {"report.md", "report.html", "parameters.json"}
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_IMAGE_SUFFIXES = {".png", ".gif", ".jpg", ".jpeg", ".svg", ".webp"}
_TABLE_RULE = re.compile(r"^\|?\s*:?-+:?\s*(\|\s*:?-+:?\s*)*\|?\s*$")


PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class ReportPaths:
    """Files written by :meth:`Report.write`.

    Attributes
    ----------
    directory : pathlib.Path
        The output folder.
    markdown, html : pathlib.Path
        ``report.md`` and ``report.html``.
    figures : tuple of pathlib.Path
        The PNG figures, in the order added.
    files : tuple of pathlib.Path
        The attached files (e.g. the residual movie), in the order added.
    parameters : pathlib.Path or None
        ``parameters.json``, if parameters were added.
    """

    directory: Path
    markdown: Path
    html: Path
    figures: tuple[Path, ...]
    files: tuple[Path, ...]
    parameters: Path | None


@dataclass(frozen=True)
class _Asset:
    """A figure or file of the report: its name in the folder and where its bytes are."""

    name: str
    kind: str  # "figure" or "file"
    data: bytes | None  # figures: the PNG bytes; files: None (read from ``source``)
    source: Path | None

    def read(self, directory: Path | None) -> bytes:
        if self.data is not None:
            return self.data
        if directory is not None and (directory / self.name).is_file():
            return (directory / self.name).read_bytes()
        if self.source is None:  # unreachable: files always have a source
            raise ValueError(f"no data for {self.name}")
        return self.source.read_bytes()


def _atomic_write_bytes(path: Path, data: bytes) -> Path:
    with _atomic_handle(path, "wb") as handle:
        handle.write(data)
    return path


def _check_name(name: object, what: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(
            f"{what} must be a file name of letters, digits, '.', '_' and '-' (starting "
            f"with a letter or digit), got {name!r}"
        )
    if name in _RESERVED:
        raise ValueError(f"{what}={name!r} is reserved for the report's own files; rename it")
    return name


def _escape_cell(value: object) -> str:
    return str(value).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def _jsonable(value: Any) -> Any:
    """``value`` as JSON-ready objects; anything unknown becomes its ``str``."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        return value if value == value and abs(value) != float("inf") else str(value)
    item = getattr(value, "item", None)  # numpy scalars
    if callable(item) and getattr(value, "ndim", None) == 0:
        return _jsonable(item())
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return str(value)


class Report:
    """Collects a report's content and writes it as Markdown and self-contained HTML.

    Parameters
    ----------
    title : str
        The report's title (its first heading and the HTML ``<title>``).
    out_dir : str or path-like, optional
        Folder of the report. When given, figures and files are written there as soon
        as they are added (a crash keeps them), and :meth:`write` defaults to it. It is
        created if missing.
    dpi : int, optional
        Resolution of figures saved from matplotlib (default 110).

    Examples
    --------
    >>> import tempfile
    >>> from lqgfourier.reporting import Report
    >>> report = Report("Demo")
    >>> report.add_text("Residuals of **two** predictors.")
    >>> report.add_table("| predictor | WFE (nm) |\\n|---|---|\\n| integrator | 12.8 |")
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     paths = report.write(tmp)
    ...     "<td>12.8</td>" in paths.html.read_text()
    True
    """

    def __init__(self, title: str, *, out_dir: PathLike | None = None, dpi: int = 110) -> None:
        if not isinstance(title, str) or not title.strip():
            raise ValueError(f"title must be a non-empty string, got {title!r}")
        self.title = title.strip()
        self.dpi = int(dpi)
        self.out_dir = None if out_dir is None else Path(out_dir)
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
        self._blocks: list[str] = []
        self._assets: dict[str, _Asset] = {}
        self._parameters: dict[str, Any] = {}
        self._n_figures = 0

    # -- content --------------------------------------------------------------------------

    def add_heading(self, text: str, *, level: int = 2) -> None:
        """Add a heading.

        Parameters
        ----------
        text : str
            The heading.
        level : int, optional
            1 to 6; 1 is the title's level (default 2).

        Raises
        ------
        ValueError
            For another level or an empty heading.
        """
        if not isinstance(level, int) or not 1 <= level <= 6:
            raise ValueError(f"level must be an integer from 1 to 6, got {level!r}")
        text = " ".join(str(text).split())
        if not text:
            raise ValueError("heading text is empty; pass some text")
        self._blocks.append("#" * level + " " + text)

    def add_text(self, markdown: str) -> None:
        """Add Markdown text.

        Parameters
        ----------
        markdown : str
            Paragraphs, lists, code blocks, inline formatting.
        """
        text = str(markdown).strip("\n")
        if text.strip():
            self._blocks.append(text)

    def add_table(self, markdown_table: str, *, caption: str | None = None) -> None:
        """Add a Markdown pipe table.

        Parameters
        ----------
        markdown_table : str
            Header row, ``|---|`` row, body rows.
        caption : str, optional
            A caption below the table.

        Raises
        ------
        ValueError
            If ``markdown_table`` is not a pipe table.
        """
        lines = [line.strip() for line in str(markdown_table).strip().splitlines()]
        if (
            len(lines) < 2
            or not all(line.startswith("|") for line in lines)
            or not _TABLE_RULE.match(lines[1])
        ):
            raise ValueError(
                "markdown_table must be a pipe table: a '| a | b |' header, a '|---|---|' "
                "rule, then rows (e.g. ReplayResult.table())"
            )
        block = "\n".join(lines)
        if caption:
            block = f"*{caption.strip()}*\n\n{block}"
        self._blocks.append(block)

    def add_figure(
        self, figure: Any, name: str, caption: str = "", *, close: bool = True
    ) -> Path | None:
        """Add a figure: a matplotlib Figure (or Axes), or the path of a PNG file.

        Parameters
        ----------
        figure : matplotlib Figure or Axes, or str or path-like
            What to show; a Figure is saved as PNG at the report's ``dpi``.
        name : str
            File name in the report folder (``".png"`` is appended if missing).
        caption : str, optional
            Caption under the figure (Markdown inline formatting allowed).
        close : bool, optional
            Close a matplotlib figure once saved (default True: a report of many
            figures does not keep them all open).

        Returns
        -------
        pathlib.Path or None
            Where the PNG was written, or None without ``out_dir`` (written by
            :meth:`write`).
        """
        if not isinstance(name, str):
            raise ValueError(f"name must be a file name (str), got {name!r}")
        if not name.lower().endswith(".png"):
            name = f"{name}.png"
        name = _check_name(name, "name")
        if name in self._assets:
            raise ValueError(f"name={name!r} is already in the report; pick another name")
        if isinstance(figure, str | os.PathLike):
            source = Path(figure)
            if not source.is_file():
                raise ValueError(f"figure {source} does not exist; pass a PNG file or a Figure")
            data = source.read_bytes()
            if not data.startswith(b"\x89PNG"):
                raise ValueError(f"figure {source} is not a PNG file")
        elif hasattr(getattr(figure, "figure", figure), "savefig"):  # an Axes has .figure
            data = figure_png(figure, dpi=self.dpi, close=close)
        else:
            raise ValueError(
                f"figure must be a matplotlib Figure or Axes or a PNG path, got "
                f"{type(figure).__name__}"
            )
        self._assets[name] = _Asset(name, "figure", data, None)
        self._n_figures += 1
        self._blocks.append(_figure_block(name, caption, f"Figure {self._n_figures}"))
        if self.out_dir is not None:
            return _atomic_write_bytes(self.out_dir / name, data)
        return None

    def add_file(self, path: PathLike, caption: str = "", *, name: str | None = None) -> Path:
        """Attach a file (e.g. the residual-movie GIF): shown if an image, else linked.

        Parameters
        ----------
        path : str or path-like
            The file; copied into the report folder unless it is already there.
        caption : str, optional
            Caption (images) or link text (other files; default the file name).
        name : str, optional
            File name in the report folder (default: the file's own name).

        Returns
        -------
        pathlib.Path
            The file's path (in the report folder when ``out_dir`` is set).
        """
        source = Path(path)
        if not source.is_file():
            raise ValueError(f"path {source} does not exist; write the file first")
        name = _check_name(source.name if name is None else name, "name")
        if name in self._assets:
            raise ValueError(f"name={name!r} is already in the report; pick another name")
        self._assets[name] = _Asset(name, "file", None, source.resolve())
        if Path(name).suffix.lower() in _IMAGE_SUFFIXES:
            self._blocks.append(_figure_block(name, caption, None))
        else:
            self._blocks.append(f"[{caption or name}]({name})")
        if self.out_dir is not None:
            return self._copy_in(self.out_dir, self._assets[name])
        return source

    def add_parameters(
        self,
        parameters: Mapping[str, Any],
        *,
        heading: str = "Parameters",
        command: Sequence[str] | str | None = None,
        packages: Sequence[str] = DEFAULT_PACKAGES,
    ) -> None:
        """Add the run's parameters, the package versions and the command line.

        Parameters
        ----------
        parameters : mapping
            Name to value (seeds, sizes, presets, ...); nested values are shown as JSON.
        heading : str, optional
            Section heading (default "Parameters").
        command : sequence of str or str, optional
            The command line that produced the report (default ``sys.argv``).
        packages : sequence of str, optional
            Packages whose versions are recorded (default :data:`DEFAULT_PACKAGES`).

        Notes
        -----
        Several calls merge into one ``parameters.json``; later keys win.
        """
        if not isinstance(parameters, Mapping):
            raise ValueError(
                f"parameters must be a mapping of name to value, got {type(parameters).__name__}"
            )
        if command is None:
            command = sys.argv
        command_line = command if isinstance(command, str) else shlex.join(map(str, command))
        versions = package_versions(packages)
        clean = _jsonable(dict(parameters))
        rows = ["| parameter | value |", "|---|---|"]
        for key, value in clean.items():
            shown = value if isinstance(value, str) else json.dumps(value)
            rows.append(f"| {_escape_cell(key)} | {_escape_cell(shown)} |")
        version_rows = ["| package | version |", "|---|---|"]
        version_rows += [f"| {k} | {_escape_cell(v)} |" for k, v in versions.items()]
        self.add_heading(heading)
        if len(rows) > 2:
            self._blocks.append("\n".join(rows))
        self._blocks.append("**Versions**\n\n" + "\n".join(version_rows))
        self._blocks.append("**Command line**\n\n```\n" + command_line + "\n```")
        self._parameters.setdefault("parameters", {}).update(clean)
        self._parameters["versions"] = versions
        self._parameters["command"] = command_line
        self._parameters["platform"] = platform.platform()

    # -- rendering ------------------------------------------------------------------------

    def markdown(self) -> str:
        """The report as Markdown (figures and files linked by relative path)."""
        return "\n\n".join([f"# {self.title}", *self._blocks]) + "\n"

    def html(self, *, directory: PathLike | None = None) -> str:
        """The report as one self-contained HTML page (figures and files as data URIs).

        Parameters
        ----------
        directory : str or path-like, optional
            Where attached files are read from if they were copied (default ``out_dir``).
        """
        folder = Path(directory) if directory is not None else self.out_dir

        def resolve(src: str) -> str:
            asset = self._assets.get(src)
            if asset is None:
                return src
            mime = mimetypes.guess_type(asset.name)[0] or "application/octet-stream"
            data = base64.b64encode(asset.read(folder)).decode("ascii")
            return f"data:{mime};base64,{data}"

        body = markdown_to_html(self.markdown(), resolve=resolve)
        return _HTML_PAGE.format(title=html.escape(self.title), style=_STYLE, body=body)

    def write(self, out_dir: PathLike | None = None) -> ReportPaths:
        """Write ``report.md``, ``report.html``, the figures and files, and the parameters.

        Parameters
        ----------
        out_dir : str or path-like, optional
            Output folder (created if missing); default the constructor's ``out_dir``.

        Returns
        -------
        ReportPaths
        """
        if out_dir is None:
            if self.out_dir is None:
                raise ValueError("no out_dir: pass write(out_dir) or Report(..., out_dir=...)")
            directory = self.out_dir
        else:
            directory = Path(out_dir)
        directory.mkdir(parents=True, exist_ok=True)
        figures, files = [], []
        for asset in self._assets.values():
            if asset.kind == "figure":
                target = directory / asset.name
                if not (target.is_file() and target.read_bytes() == asset.data):
                    _atomic_write_bytes(target, asset.data or b"")
                figures.append(target)
            else:
                files.append(self._copy_in(directory, asset))
        parameters = None
        if self._parameters:
            parameters = atomic_write_json(directory / "parameters.json", self._parameters)
        # The Markdown last but one and the HTML last: once report.html exists, everything
        # it was built from is on disk.
        markdown = atomic_write_text(directory / "report.md", self.markdown())
        page = atomic_write_text(directory / "report.html", self.html(directory=directory))
        return ReportPaths(
            directory=directory,
            markdown=markdown,
            html=page,
            figures=tuple(figures),
            files=tuple(files),
            parameters=parameters,
        )

    @staticmethod
    def _copy_in(directory: Path, asset: _Asset) -> Path:
        target = directory / asset.name
        source = asset.source
        if source is None or (target.exists() and target.resolve() == source):
            return target
        with _atomic_handle(target, "wb") as handle, source.open("rb") as src:
            shutil.copyfileobj(src, handle)
        return target


def _figure_block(name: str, caption: str, label: str | None) -> str:
    caption = " ".join(str(caption).split())
    alt = re.sub(r"[\[\]*_`]", "", caption) or name
    block = f"![{alt}]({name})"
    text = f"{label}: {caption}" if label and caption else (label or caption)
    if text:
        block += f"\n\n*{text}*"
    return block


def _markdown_parser(resolve: Callable[[str], str]) -> MarkdownIt:
    """CommonMark with pipe tables; raw HTML is escaped; targets go through ``resolve``."""
    parser = MarkdownIt("commonmark", {"html": False}).enable("table")

    def resolve_targets(state: StateCore) -> None:
        for block in state.tokens:
            for token in block.children or ():
                if token.type == "image":
                    token.attrSet("src", resolve(str(token.attrGet("src"))))
                elif token.type == "link_open":
                    target = str(token.attrGet("href"))
                    resolved = resolve(target)
                    if resolved != target:  # an embedded file: keep its name for "save as"
                        token.attrSet("href", resolved)
                        token.attrSet("download", target)

    parser.core.ruler.push("resolve_targets", resolve_targets)
    return parser


def markdown_to_html(text: str, *, resolve: Callable[[str], str] | None = None) -> str:
    """Convert Markdown (CommonMark with pipe tables) to an HTML fragment.

    Rendered by markdown-it-py. HTML in the input is escaped, not passed through.

    Parameters
    ----------
    text : str
        Markdown.
    resolve : callable, optional
        Maps an image or link target to the URL to use (e.g. a ``data:`` URI); a link
        whose target it changes also gets a ``download`` attribute with the old target.

    Returns
    -------
    str
        HTML (no ``<html>`` wrapper).

    Examples
    --------
    >>> from lqgfourier.reporting import markdown_to_html
    >>> print(markdown_to_html("Residual of **PFC** in `nm`: ![map](map.png)"))
    <p>Residual of <strong>PFC</strong> in <code>nm</code>: <img src="map.png" alt="map" /></p>
    <BLANKLINE>
    """
    return _markdown_parser(resolve or (lambda target: target)).render(str(text))


_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; max-width: 60rem;
       margin: 2rem auto; padding: 0 1rem; line-height: 1.5; color: #1a1a1a; }
h1, h2, h3 { line-height: 1.2; }
table { border-collapse: collapse; margin: 1rem 0; font-size: 0.92rem; }
th, td { border: 1px solid #bbb; padding: 0.25rem 0.6rem; }
th { background: #f0f0f0; }
img { max-width: 100%; height: auto; display: block; margin: 1rem 0 0.25rem; }
pre { background: #f6f6f6; padding: 0.6rem; overflow-x: auto; }
code { font-family: ui-monospace, "SFMono-Regular", Menlo, monospace; font-size: 0.9em; }
"""


_HTML_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>{style}</style>
</head>
<body>
{body}
</body>
</html>
"""
