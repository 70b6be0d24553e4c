"""Tests of lqgfourier.reporting.report: Markdown and self-contained HTML, figures, files,
parameters; and of the figure helpers in lqgfourier.plotting.figures."""

from __future__ import annotations

import base64
import importlib.metadata
import io
import json
import re
from html.parser import HTMLParser

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

import lqgfourier as lf
from lqgfourier.plotting import figures, write_residual_movie
from lqgfourier.reporting import (
    Report,
    ReportPaths,
    markdown_to_html,
    package_versions,
    source_commit,
)

TABLE = "| predictor | WFE mean (nm) |\n|---|---|\n| integrator | 12.84 |\n| pfc | 6.48 |"


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _figure():
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1, 2], [1, 0, 1])
    return fig


def _links(markdown: str) -> list[str]:
    return re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", markdown)


class _Tables(HTMLParser):
    """The text of every table cell, as tables of rows, read by the standard library."""

    def __init__(self, page: str) -> None:
        super().__init__()
        self.tables: list[list[list[str]]] = []
        self._cell: list[str] | None = None
        self.feed(page)

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1][-1].append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _rows(page: str) -> list[list[str]]:
    return [row for table in _Tables(page).tables for row in table]


def _data_uris(page: str) -> dict[str, list[bytes]]:
    found: dict[str, list[bytes]] = {}
    for mime, data in re.findall(r'(?:src|href)="data:([\w/+-]+);base64,([A-Za-z0-9+/=]+)"', page):
        found.setdefault(mime, []).append(base64.b64decode(data))
    return found


def test_full_report_markdown_html_and_files(tmp_path):
    movie_panels = {"turbulence": np.random.default_rng(0).normal(size=(9, 12, 12))}
    movie = write_residual_movie(movie_panels, tmp_path / "movie-src.gif", dpi=30)
    out = tmp_path / "report"
    report = Report("Battle", out_dir=out)
    report.add_heading("Results")
    report.add_text("Three predictors at lag 2; the **EOF** wins.")
    report.add_table(TABLE, caption="WFE over the inner 7 m")
    report.add_figure(_figure(), "rms-time", "Residual RMS versus time")
    report.add_file(movie, "Residual movie")
    report.add_file(_write(tmp_path / "runs.csv", b"name,wfe\nintegrator,12.8\n"), "the CSV")
    paths = report.write()

    assert isinstance(paths, ReportPaths) and paths.directory == out
    assert paths.figures == (out / "rms-time.png",)
    assert paths.files == (out / "movie-src.gif", out / "runs.csv")
    markdown = paths.markdown.read_text()
    # Every link of report.md points at a file beside it.
    links = _links(markdown)
    assert links == ["rms-time.png", "movie-src.gif", "runs.csv"]
    assert all((out / link).is_file() for link in links)
    assert "| integrator | 12.84 |" in markdown

    page = paths.html.read_text()
    assert _rows(page) == [
        ["predictor", "WFE mean (nm)"],
        ["integrator", "12.84"],
        ["pfc", "6.48"],
    ]
    assert "<strong>EOF</strong>" in page
    uris = _data_uris(page)
    assert uris["image/png"] == [(out / "rms-time.png").read_bytes()]
    assert uris["image/gif"] == [movie.read_bytes()]
    assert uris["text/csv"] == [b"name,wfe\nintegrator,12.8\n"]
    assert 'download="runs.csv"' in page
    # Self-contained: nothing is fetched from elsewhere.
    assert not re.search(r'src="(?!data:)', page)
    assert "<script" not in page and "<link" not in page
    with Image.open(out / "movie-src.gif") as gif:
        assert gif.n_frames == 9
    assert paths.parameters is None


def _write(path, data: bytes):
    path.write_bytes(data)
    return path


def test_figures_are_written_as_they_are_added(tmp_path):
    report = Report("Crash-safe", out_dir=tmp_path)
    written = report.add_figure(_figure(), "first", "one")
    assert written == tmp_path / "first.png" and written.read_bytes().startswith(b"\x89PNG")
    assert not (tmp_path / "report.md").exists()  # the report itself only at write()
    assert plt.get_fignums() == []  # the figure was closed once saved
    report.add_figure(_figure(), "second.png", "two")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["first.png", "second.png"]


def test_report_without_out_dir_writes_everything_at_write(tmp_path):
    report = Report("Later")
    assert report.add_figure(_figure(), "f", "caption") is None
    fig = _figure()
    png = tmp_path / "given.png"
    fig.savefig(png)
    report.add_figure(png, "copied", "from a PNG file")
    report.add_figure(_figure().axes[0], "from-axes")  # an Axes gives its figure
    paths = report.write(tmp_path / "out")
    assert [p.name for p in paths.figures] == ["f.png", "copied.png", "from-axes.png"]
    assert (tmp_path / "out" / "copied.png").read_bytes() == png.read_bytes()
    assert "*Figure 2: from a PNG file*" in paths.markdown.read_text()
    # Writing again gives the same files and leaves no temporary file behind.
    before = paths.html.read_text()
    again = report.write(tmp_path / "out")
    assert again.html.read_text() == before
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["copied.png", "f.png", "from-axes.png", "report.html", "report.md"]
    with pytest.raises(ValueError, match="no out_dir"):
        Report("x").write()


def test_parameters_versions_and_command_line(tmp_path):
    report = Report("Rerun me")
    report.add_parameters(
        {
            "seed": 3,
            "preset": "quick",
            "sizes": {"train": 1000, "test": 500},
            "r0": np.float64(0.15),
        },
        command=["lqgfourier", "battle", "--quick", "--out", "my dir"],
    )
    paths = report.write(tmp_path)
    numpy_version = importlib.metadata.version("numpy")
    for text in (paths.markdown.read_text(), paths.html.read_text()):
        assert "seed" in text and "quick" in text and "0.15" in text
        assert "lqgfourier battle --quick --out 'my dir'" in text
        assert numpy_version in text and "hcipy" in text and "filterpy" in text
    rows = _rows(paths.html.read_text())
    assert ["seed", "3"] in rows and ["numpy", numpy_version] in rows
    saved = json.loads(paths.parameters.read_text())
    assert saved["parameters"] == {
        "seed": 3,
        "preset": "quick",
        "sizes": {"train": 1000, "test": 500},
        "r0": 0.15,
    }
    assert saved["versions"]["scipy"] == importlib.metadata.version("scipy")
    assert saved["versions"]["lqgfourier"] == lf.__version__
    assert saved["command"] == "lqgfourier battle --quick --out 'my dir'"


def test_package_versions_marks_missing_packages():
    versions = package_versions(["numpy", "surely-not-a-package-xyz"])
    assert versions["numpy"] == importlib.metadata.version("numpy")
    assert versions["surely-not-a-package-xyz"] == "not installed"
    assert "python" in versions


def test_replay_table_renders_as_an_html_table():
    rng = np.random.default_rng(0)
    data = lf.Modes(np.cumsum(rng.normal(size=(200, 2)), axis=0), dt=1e-3)
    train, test = data.split(100)
    result = lf.replay({"integrator": lf.Integrator(lag=2).fit(train)}, test)
    report = Report("Table")
    report.add_table(result.table())
    rows = _rows(report.html())
    assert len(rows) == 2  # header and one predictor
    assert rows[1][:2] == ["integrator", f"{result['integrator'].mean_nm:.3g}"]


def test_markdown_to_html_blocks_and_inline():
    text = "\n".join(
        [
            "## A *title* with `code`",
            "",
            "Line one",
            "continued.",
            "",
            "- first",
            "- second",
            "",
            "```python",
            "x = 2 ** 3  # **not bold**",
            "```",
            "",
            "| left | centre | right |",
            "|:---|:---:|---:|",
            "| a \\| b | `c\\|d` | 3 |",
        ]
    )
    page = markdown_to_html(text)
    assert "<h2>A <em>title</em> with <code>code</code></h2>" in page
    assert "<p>Line one\ncontinued.</p>" in page
    assert re.search(r"<ul>\s*<li>first</li>\s*<li>second</li>\s*</ul>", page)
    assert '<pre><code class="language-python">x = 2 ** 3  # **not bold**\n</code></pre>' in page
    # An escaped bar is a literal bar, in code spans too (GitHub's tables).
    assert _rows(page) == [["left", "centre", "right"], ["a | b", "c|d", "3"]]
    for align in ("left", "center", "right"):
        assert f'<td style="text-align:{align}">' in page


def test_markdown_to_html_escapes_html_in_text_and_code():
    page = markdown_to_html(
        "Tom & Jerry <script>alert(1)</script> <b>bold?</b>\n\n`<i>` and\n\n```\n<div>\n```"
    )
    assert "<script" not in page and "<b>" not in page and "<div>" not in page
    assert "Tom &amp; Jerry &lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "<code>&lt;i&gt;</code>" in page
    assert "<pre><code>&lt;div&gt;\n</code></pre>" in page


def test_markdown_to_html_resolves_images_and_links():
    embedded = {"fig.png": "data:image/png;base64,AAAA", "runs.csv": "data:text/csv;base64,eA=="}
    calls = []

    def resolve(target):
        calls.append(target)
        return embedded.get(target, target)

    page = markdown_to_html(
        "![alt text](fig.png)\n\n[the data](runs.csv) and [a site](https://example.org/?a=1&b=2)",
        resolve=resolve,
    )
    assert '<img src="data:image/png;base64,AAAA" alt="alt text"' in page
    # A link whose target was replaced keeps its file name for "save as"; others do not.
    assert '<a href="data:text/csv;base64,eA==" download="runs.csv">the data</a>' in page
    assert '<a href="https://example.org/?a=1&amp;b=2">a site</a>' in page
    assert calls == ["fig.png", "runs.csv", "https://example.org/?a=1&b=2"]
    assert '<img src="fig.png"' in markdown_to_html("![x](fig.png)")  # no resolve: as given


def test_bad_inputs_raise_clear_errors(tmp_path):
    report = Report("Bad", out_dir=tmp_path)
    with pytest.raises(ValueError, match="pipe table"):
        report.add_table("predictor, wfe\nintegrator, 12")
    report.add_figure(_figure(), "same")
    with pytest.raises(ValueError, match="already in the report"):
        report.add_figure(_figure(), "same")
    with pytest.raises(ValueError, match="reserved"):
        report.add_file(_write(tmp_path / "x.txt", b"x"), name="report.md")
    with pytest.raises(ValueError, match="file name"):
        report.add_figure(_figure(), "../escape")
    with pytest.raises(ValueError, match="does not exist"):
        report.add_file(tmp_path / "missing.gif")
    with pytest.raises(ValueError, match="not a PNG"):
        report.add_figure(_write(tmp_path / "fake.png", b"GIF89a"), "fake")
    with pytest.raises(ValueError, match="matplotlib Figure"):
        report.add_figure(42, "number")
    with pytest.raises(ValueError, match="level"):
        report.add_heading("x", level=7)
    with pytest.raises(ValueError, match="mapping"):
        report.add_parameters([("seed", 1)])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="title"):
        Report("  ")


def test_figure_png_and_its_errors():
    fig = _figure()
    data = figures.figure_png(fig.axes[0], dpi=40, close=False)
    with Image.open(io.BytesIO(data)) as image:
        assert image.format == "PNG" and image.size == (120, 80)  # 3 x 2 in at 40 dpi
    assert plt.fignum_exists(fig.number)
    figures.figure_png(fig, dpi=40)
    assert not plt.fignum_exists(fig.number)
    with pytest.raises(ValueError, match="matplotlib Figure or Axes, got str"):
        figures.figure_png("figure.png")


def test_use_noninteractive_backend_switches_only_from_a_gui_backend(monkeypatch):
    switched = []
    monkeypatch.setattr(matplotlib, "use", switched.append)
    for backend, expected in (("QtAgg", ["Agg"]), ("TkAgg", ["Agg"]), ("agg", []), ("pdf", [])):
        switched.clear()
        monkeypatch.setattr(matplotlib, "get_backend", lambda b=backend: b)
        figures.use_noninteractive_backend()
        assert switched == expected, backend
    inline = "module://matplotlib_inline.backend_inline"  # Jupyter's: left alone
    monkeypatch.setattr(matplotlib, "get_backend", lambda: inline)
    switched.clear()
    assert figures.use_noninteractive_backend() == inline and switched == []


def test_source_commit_names_this_checkout():
    state = source_commit()
    if state is None:
        pytest.skip("lqgfourier is not running from a git checkout")
    assert re.fullmatch(r"[0-9a-f]{7,40}", state["commit"])
    assert all(path.startswith("src/") for path in state["local_changes"])
