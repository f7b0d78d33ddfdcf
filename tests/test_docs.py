"""The documentation: README length, working links, generated tables equal to what the code
computes now, and no words of the project's history in any file of the repository."""

import os
from pathlib import Path
import re
import subprocess

import pytest

from heli_control.tools import docs_tables as D

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
PAGES = [README, *sorted((REPO / "docs").glob("*.md"))]

#: Words that tell the project's history instead of describing the software as it is.
HISTORY = [r"\bissues? #?\d", r"\(issue", r"\bsessions? \d", r"\bthis session\b",
           r"before the refactor", r"per-change"]
#: A Markdown link or image: [text](target) or ![alt](target).
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def test_readme_is_short():
    assert len(README.read_text().splitlines()) <= 260


def test_the_documentation_pages_exist():
    names = {p.name for p in PAGES}
    assert {"README.md", "paper-study.md", "faults.md", "integration.md", "performance.md",
            "architecture.md"} <= names


def _anchors(path: Path) -> set[str]:
    """GitHub's anchors of the headings of a Markdown file."""
    out = set()
    in_code = False
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            in_code = not in_code
        m = None if in_code else re.match(r"#{1,6} +(.*)", line)
        if m:
            text = re.sub(r"[`*]", "", m.group(1).strip().lower())
            out.add(re.sub(r"[^\w\- ]", "", text).replace(" ", "-"))
    return out


def _links(path: Path):
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)
    return [t for t in LINK.findall(text) if not re.match(r"[a-z]+:", t)]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_relative_link_points_to_an_existing_file(page):
    bad = []
    for target in _links(page):
        file, _, anchor = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        if not dest.exists():
            bad.append(target)
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"{target} (no such heading)")
    assert bad == []


def test_every_generated_block_is_known_and_filled():
    for page in PAGES:
        for name, body in D.generated_blocks(page.read_text()).items():
            assert name in D.BLOCKS or name == "performance", (page.name, name)
            assert body.strip(), f"{page.name}: block {name} is empty (run scripts/make_docs.sh)"


@pytest.mark.parametrize("package", D.PACKAGES)
def test_module_tables_list_every_module_with_its_docstring(package):
    blocks = D.generated_blocks((REPO / "docs" / "architecture.md").read_text())
    assert blocks[f"modules-{package}"].rstrip("\n") == D.modules_block(package)


def _cell_differences(page: str, code: str) -> list[str]:
    """Where a documented table differs from the code's, row by row and cell by cell."""
    def rows(body):
        return [[c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
                for line in body.strip().splitlines()]
    documented, computed = rows(page), rows(code)
    out = [f"{len(documented)} rows in the page, {len(computed)} from the code"
           ] if len(documented) != len(computed) else []
    for i, (a, b) in enumerate(zip(documented, computed)):
        out += [f"row {i} ({a[0] if a else ''}), column {j}: page {x!r}, code {y!r}"
                for j, (x, y) in enumerate(zip(a, b)) if x != y]
    return out


def test_every_generated_block_equals_what_the_code_computes_now():
    """Every block of README.md and docs/*.md that scripts/make_docs.sh writes (but the
    performance figures, a measurement of one machine), computed again from the code (every
    run once, on every core, on the compiled engine where it flies them) and compared cell by
    cell with the page."""
    pages = {name: (page, body) for page in PAGES
             for name, body in D.generated_blocks(page.read_text()).items()
             if name != "performance"}
    assert set(pages) == set(D.BLOCKS), set(pages) ^ set(D.BLOCKS)
    jobs = {name: kw for block in D.BLOCKS.values() for name, kw in block[0]()}
    results = D.run_all(list(jobs.items()), workers=os.cpu_count() or 1)
    stale = {}
    for name, (page, body) in sorted(pages.items()):
        code = D.BLOCKS[name][1](results)
        if body.rstrip("\n") != code.rstrip("\n"):
            stale[f"{page.name}: {name}"] = _cell_differences(body, code) or ["text differs"]
    assert not stale, f"run scripts/make_docs.sh: {stale}"


def _repository_text_files():
    names = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                           cwd=REPO, capture_output=True, text=True, check=True).stdout.split("\n")
    for name in sorted(set(filter(None, names))):
        path = REPO / name
        if not path.is_file() or path == Path(__file__).resolve():
            continue
        data = path.read_bytes()
        if b"\0" in data:
            continue
        try:
            yield name, data.decode("utf-8")
        except UnicodeDecodeError:
            continue


def test_no_file_tells_the_project_history():
    hits = []
    for name, text in _repository_text_files():
        for n, line in enumerate(text.splitlines(), 1):
            for pattern in HISTORY:
                if re.search(pattern, line, re.I):
                    hits.append(f"{name}:{n}: {line.strip()[:80]}")
    assert hits == []
