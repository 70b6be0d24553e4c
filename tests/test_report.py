"""Tests of lqgfourier.report: Markdown and self-contained HTML, figures, files, parameters."""

from __future__ import annotations

import base64
import importlib.metadata
import json
import re

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

import lqgfourier as lf
from lqgfourier.plotting import write_residual_movie
from lqgfourier.reporting import Report, ReportPaths, markdown_to_html, package_versions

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
    assert "<td>integrator</td><td>12.84</td>" in page and "<td>6.48</td>" in page
    assert "<th>WFE mean (nm)</th>" in page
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
    page = paths.html.read_text()
    assert "<td>seed</td><td>3</td>" in page
    assert f"<td>numpy</td><td>{numpy_version}</td>" in page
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
    page = report.html()
    summary = result["integrator"]
    assert f"<td>{summary.mean_nm:.3g}</td>" in page
    assert page.count("<tr>") == 2  # header and one predictor


def test_markdown_to_html_subset():
    text = "\n".join(
        [
            "## A *title* with `code`",
            "",
            "Line one",
            "continued & <escaped>.",
            "",
            "- first",
            "- second with [a link](https://example.org/?a=1&b=2)",
            "",
            "1. one",
            "2. two",
            "",
            "```python",
            "x = '<b>' * 2  # **not bold**",
            "```",
            "",
            "| left | centre | right |",
            "|:---|:---:|---:|",
            "| a \\| b | `c\\|d` | 3 |",
            "",
            "![alt text](image.png)",
            "",
            "## A *title* with `code`",
        ]
    )
    page = markdown_to_html(text, resolve=lambda src: "resolved:" + src)
    assert '<h2 id="a-title-with-code">A <em>title</em> with <code>code</code></h2>' in page
    assert '<h2 id="a-title-with-code-1">' in page  # repeated headings get unique ids
    assert "<p>Line one continued &amp; &lt;escaped&gt;.</p>" in page
    assert (
        '<ul><li>first</li><li>second with <a href="resolved:https://example.org/?a=1&amp;b=2"'
        in page
    )
    assert "<ol><li>one</li><li>two</li></ol>" in page
    assert (
        "<pre><code class=\"language-python\">x = '&lt;b&gt;' * 2  # **not bold**"
        "</code></pre>" in page
    )
    assert (
        '<th style="text-align:left">left</th><th style="text-align:center">centre</th>'
        '<th style="text-align:right">right</th>' in page
    )
    assert '<td style="text-align:left">a | b</td>' in page
    assert '<td style="text-align:center"><code>c|d</code></td>' in page
    assert '<img src="resolved:image.png" alt="alt text">' in page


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
