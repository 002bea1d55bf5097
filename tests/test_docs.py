"""The documentation site: it builds with warnings as errors, and its examples run."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from drake_metaloco.__main__ import COMMANDS

ROOT = Path(__file__).resolve().parents[1]


def test_the_documentation_site_builds_with_warnings_as_errors(tmp_path):
    pytest.importorskip("mkdocs", reason="the [docs] extra is not installed")
    site = tmp_path / "site"
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env=os.environ | {"NO_MKDOCS_2_WARNING": "1"},
    )
    assert result.returncode == 0, result.stderr[-3000:]
    # Pages are NAME.html, linked as files: the site reads opened from disk (no listings).
    api = (site / "api.html").read_text()
    assert "MakeScenarioDiagram" in api and "ForwardModel" in api
    assert not (site / "api").exists()
    index = (site / "index.html").read_text()
    assert 'href="scenarios.html"' in index and not re.search(r'href="(?!https?:)[^"#]*/"', index)
    # Wide tables scroll sideways.
    assert 'href="stylesheets/extra.css"' in index
    assert "overflow-x: auto" in (site / "stylesheets" / "extra.css").read_text()
    # An included report's title sits below the section it is in: one h1 per page.
    studies = (site / "studies.html").read_text()
    assert re.findall(r"<h1 id=", studies) == ["<h1 id="]
    assert '<h3 id="study-amputation"' in studies
    # The reports are included from results/, not retyped: the page shows the report's rows.
    table1 = (ROOT / "results" / "table1" / "report.md").read_text()
    first_row = next(line for line in table1.splitlines() if line.startswith("| meta"))
    assert first_row.split("|")[2].strip() in (site / "index.html").read_text()


@pytest.mark.parametrize("page", ["docs/build-your-own-diagram.md", "README.md"])
def test_the_python_examples_run_as_written(page):
    page = (ROOT / page).read_text()
    blocks = re.findall(r"```python\n(.*?)```", page, flags=re.DOTALL)
    assert blocks, "the page has no Python example"
    for code in blocks:
        result = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT
        )
        assert result.returncode == 0, result.stderr[-3000:]


def test_the_front_page_is_short_and_links_only_to_what_exists():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 200
    targets = re.findall(r"\]\((?!https?://)([^)#]+)\)", readme)
    assert targets and all((ROOT / target).exists() for target in targets), targets


# A measured figure as the reports write it: a mean ± spread, a success rate, a p-value,
# a count of episodes ("20 episodes"), "N of M" or a distance in metres. A page includes the
# report that holds it (pymdownx.snippets) instead of typing it; the README, which GitHub
# renders without snippets, types a figure only beside the report it is copied from.
MEAN_SPREAD = r"−?\d+(?:\.\d+)? ± \d+(?:\.\d+)?"
MEASURED = re.compile(
    rf"{MEAN_SPREAD}|(?<![≥≤<>] )\b\d+(?:\.\d+)? %|\bp [=<] [0-9.e+−-]+\d|\b\d+ of \d+\b"
    r"|\b\d+ episodes?\b|−?\b\d+\.\d+ m\b(?!/)"
)
# On the documentation site's own pages, the figures no setting can be mistaken for.
RETYPED = re.compile(rf"{MEAN_SPREAD}|(?<![≥≤<>] )\b\d+(?:\.\d+)? %|\bp [=<] \d|\b\d+ of \d+\b")
REPORT = re.compile(r"results/[\w.-]+/report\.md")
SNIPPET = re.compile(r'^--8<-- "([^":]+)(?::(-?\d*)(?::(-?\d*))?)?"\s*$', flags=re.MULTILINE)


def _same(text: str) -> str:
    """The README's typography next to the reports' plain text (a minus sign, italics)."""
    return text.replace("−", "-").replace("*", "")


def _table_rows(text: str) -> list[list[str]]:
    return [
        [cell.strip() for cell in line.strip().strip("|").split("|")]
        for line in text.splitlines()
        if line.startswith("|") and not line.startswith("|---")
    ]


def _readme_results() -> list[tuple[str, list[str]]]:
    """The README's results section as (block, the reports that block cites), a block without
    a citation of its own (a table under its heading line) citing the block before it."""
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Results beside the paper's", 1)[1].split("\n## ", 1)[0]
    blocks, cited = [], []
    for block in re.split(r"\n\s*\n", section):
        cited = REPORT.findall(block) or cited
        blocks.append((block, cited))
    return blocks


def test_every_figure_in_the_readme_results_is_in_the_report_beside_it():
    blocks = _readme_results()
    assert any(MEASURED.search(block) for block, _ in blocks), "the section has no figures"
    for block, cited in blocks:
        figures = MEASURED.findall(block)
        if not figures:
            continue
        assert cited, f"figures {figures} name no report: {block[:200]!r}"
        assert all((ROOT / path).is_file() for path in cited), cited
        reports = _same("\n".join((ROOT / path).read_text() for path in cited))
        missing = [figure for figure in figures if _same(figure) not in reports]
        assert not missing, f"{missing} are not in {cited} (a figure retyped, then re-run?)"


def test_the_readme_table_rows_are_the_report_rows_they_copy():
    """Cell by cell: a README table row is the report's row of that label (the paper's rows
    the one under it), so a figure cannot drift into another column or row."""
    tables = [(block, cited) for block, cited in _readme_results() if block.startswith("|")]
    assert tables
    for block, cited in tables:
        (report_path,) = cited
        report_rows = _table_rows((ROOT / report_path).read_text())
        labels = [_same(row[0]) for row in report_rows]
        previous = None
        for row in _table_rows(block)[1:]:
            label = _same(row[0])
            if label == "paper":
                assert previous is not None, row
                index = previous + 1
                assert labels[index] == "paper", (report_path, row)
            else:
                assert label in labels, f"no row {label!r} in {report_path}"
                index = previous = labels.index(label)
            copied = [_same(cell) for cell in row[1:]]
            assert copied == [_same(cell) for cell in report_rows[index][1 : len(row)]], (
                f"{report_path}, row {label!r}: {copied} against {report_rows[index]}"
            )


def test_no_page_of_the_site_retypes_a_measured_figure():
    """Its figures come in through snippets of the reports and model cards."""
    for page in sorted((ROOT / "docs").glob("*.md")):
        text = SNIPPET.sub("", page.read_text())
        retyped = RETYPED.findall(text)
        assert not retyped, f"{page.name} types {retyped}: include the report that holds them"


def test_a_line_range_snippet_selects_whole_paragraphs():
    """An included line range starts and ends at a paragraph's edge, and one of a study's
    report starts at its episodes line (line 5, where `evaluate` writes it), so a report or
    model card that grows shows up here, not as half a sentence on the site."""
    ranges = 0
    for page in sorted((ROOT / "docs").glob("*.md")):
        for path, start, end in SNIPPET.findall(page.read_text()):
            if not start:
                continue
            ranges += 1
            lines = (ROOT / path).read_text().splitlines()
            first = int(start)
            last = int(end) if end else len(lines)
            assert 1 <= first <= last <= len(lines), (page.name, path, start, end)
            assert first == 1 or not lines[first - 2].strip(), (page.name, path, first)
            assert last == len(lines) or not lines[last].strip(), (page.name, path, last)
            assert lines[first - 1].strip(), (page.name, path, first)
            if REPORT.fullmatch(path):
                assert lines[0].startswith("# Study `"), path
                assert re.match(r"\d+ episodes? per cell", lines[first - 1]), (path, first)
    assert ranges


PROGRAM_MODULES = COMMANDS  # every program by the name `python -m drake_metaloco` takes
COMMAND = re.compile(rf"python -m drake_metaloco[. ]({'|'.join(PROGRAM_MODULES)})\b([^`\n]*)")


def _program_flags(module: str) -> set[str]:
    """The option strings of the parser the program's main builds."""
    import importlib

    from drake_metaloco.programs.cli import ProgramParser

    built = []

    def capture(self, *args, **kwargs):
        built.append(self)
        raise SystemExit

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(ProgramParser, "parse_args", capture)
        with pytest.raises(SystemExit):
            importlib.import_module(module).main([])
    return {flag for action in built[0]._actions for flag in action.option_strings}


def test_every_command_in_the_pages_and_model_cards_uses_flags_that_exist():
    """A command a page, a report or a model card tells the reader to run has only its
    program's flags (a model card once said `train --resume`, a flag long gone)."""
    flags = {name: _program_flags(module) for name, module in PROGRAM_MODULES.items()}
    pages = [ROOT / "README.md", *(ROOT / "docs").rglob("*.md")]
    pages += [*(ROOT / "models").rglob("*.md"), *(ROOT / "results").rglob("*.md")]
    stale, commands = [], 0
    for page in pages:
        text = page.read_text().replace("\\\n", " ")  # a command's continued lines
        for program, rest in COMMAND.findall(text):
            commands += 1
            for flag in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", rest):
                if flag not in flags[program]:
                    stale.append(f"{page.relative_to(ROOT)}: {program} {flag}")
    assert commands >= 50, commands
    assert stale == []


def test_the_readme_names_every_shipped_model_of_the_a1():
    """The README once said the A1 had no trained experts, beside four of them."""
    readme = (ROOT / "README.md").read_text()
    shipped = sorted(path.parent for path in (ROOT / "models" / "learned").glob("*/a1*/*.json"))
    assert len(shipped) >= 4
    for folder in shipped:
        kind = "expert" if folder.parent.name == "experts" else "meta"
        assert f"`{kind}:{folder.name}`" in readme, folder.name


def test_an_included_reports_headings_start_below_its_section(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "included_headings", ROOT / "docs" / "hooks" / "included_headings.py"
    )
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    (tmp_path / "report.md").write_text("# Study\n\ntext\n\n## Plot\n\n```\n# not a heading\n```\n")
    page = '# Page\n\n## Reports\n\n--8<-- "report.md"\n\n## After\n\n--8<-- "report.md:3:"\n'
    assert hook.demote_included(page, [tmp_path]).splitlines() == [
        *("# Page", "", "## Reports", ""),
        *("### Study", "", "text", "", "#### Plot", "", "```", "# not a heading", "```", ""),
        *("## After", ""),
        *("text", "", "### Plot", "", "```", "# not a heading", "```"),
    ]
