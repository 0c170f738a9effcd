"""The shipped documentation: every citation of docs/DESIGN.md and docs/REFERENCES.md in the code,
the tests and the docs points at a section that exists, and every relative link in the Markdown
files resolves to a file in the repository. Pure file reading (no package import), so it is fast.

Citation forms: ``docs/DESIGN.md §4`` or ``§4.2`` (a heading numbered ``4.`` / ``4.2``) and
``docs/REFERENCES.md "Contact"`` (a heading with exactly that text), possibly followed by more
quoted headings: ``docs/REFERENCES.md "SDF and BVH queries", "Contact" and "Sculpt resolution"``.
Inside docs/ the same citations may be written without the ``docs/`` and ``.md``.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
DESIGN = DOCS / "DESIGN.md"
REFERENCES = DOCS / "REFERENCES.md"
THIS = Path(__file__).resolve()

# DESIGN[.md] §N[.M...]
DESIGN_CITE = re.compile(r"DESIGN(?:\.md)?\s*§\s*(\d+(?:\.\d+)*)")
# REFERENCES[.md] "A"[, "B"][ and "C"] (the quoted headings may continue over a line break)
REFERENCES_CITE = re.compile(r'REFERENCES(?:\.md)?,?\s*((?:"[^"]{1,80}")(?:(?:\s*,\s*|\s+and\s+|\s+)"[^"]{1,80}")*)')
QUOTED = re.compile(r'"([^"]{1,80})"')
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
# [text](target) and ![alt](target), target without spaces; an optional "title" after it
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")


def _headings(path: Path) -> list[str]:
    """The text of every Markdown heading of ``path`` outside fenced code blocks."""
    out, fenced = [], False
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        m = None if fenced else HEADING.match(line)
        if m:
            out.append(m.group(2).strip())
    return out


def _design_sections() -> set[str]:
    """Section numbers of DESIGN.md: a heading "4. File contracts" is "4", "4.2 Tet cage" is "4.2"."""
    out = set()
    for h in _headings(DESIGN):
        m = re.match(r"§?\s*(\d+(?:\.\d+)*)\.?\s", h + " ")
        if m:
            out.add(m.group(1))
    return out


def _cited_files() -> list[Path]:
    """Every file whose citations must hold: the package, the tests (not this file), the docs and
    the README."""
    files = sorted((ROOT / "muscle_cli").rglob("*.py")) + sorted((ROOT / "tests").rglob("*.py"))
    files += sorted(DOCS.glob("*.md")) + [ROOT / "README.md"]
    return [f for f in files if f.resolve() != THIS]


def _citations() -> list[tuple[str, int, str, str]]:
    """(file relative to the repo, line, "design" | "references", section) for every citation."""
    out = []
    for f in _cited_files():
        text = f.read_text(encoding="utf-8")
        rel = str(f.relative_to(ROOT))
        for m in DESIGN_CITE.finditer(text):
            out.append((rel, text.count("\n", 0, m.start()) + 1, "design", m.group(1)))
        for m in REFERENCES_CITE.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            out.extend((rel, line, "references", " ".join(q.split())) for q in QUOTED.findall(m.group(1)))
    return out


def _markdown_files() -> list[Path]:
    return sorted(DOCS.glob("*.md")) + [ROOT / "README.md"]


def test_shipped_docs_exist():
    assert DESIGN.is_file() and REFERENCES.is_file()
    assert _design_sections() >= {"1", "2", "3", "4", "5", "6"}
    assert len(_headings(REFERENCES)) >= 10


def test_the_patterns_see_the_forms_in_use():
    text = ('x (docs/DESIGN.md §4.2) y docs/REFERENCES.md "SDF and BVH queries",\n"Contact" and "Sculpt resolution".'
            ' (DESIGN §6, REFERENCES "Time\nintegration")')
    assert [m.group(1) for m in DESIGN_CITE.finditer(text)] == ["4.2", "6"]
    found = [" ".join(q.split()) for m in REFERENCES_CITE.finditer(text) for q in QUOTED.findall(m.group(1))]
    assert found == ["SDF and BVH queries", "Contact", "Sculpt resolution", "Time integration"]
    assert LINK.findall("see [a](b.md#x) and ![img](docs/p.png) or [w](https://e.org)") == \
        ["b.md#x", "docs/p.png", "https://e.org"]


def test_the_code_cites_the_docs():
    # guards against a walk that silently finds nothing
    kinds = {k for _, _, k, _ in _citations()}
    assert kinds == {"design", "references"}


@pytest.mark.parametrize("where,line,kind,section", _citations(), ids=lambda v: str(v))
def test_citation_resolves(where, line, kind, section):
    if kind == "design":
        assert section in _design_sections(), f"{where}:{line}: docs/DESIGN.md has no §{section}"
    else:
        assert section in _headings(REFERENCES), f'{where}:{line}: docs/REFERENCES.md has no heading "{section}"'


def test_code_and_tests_cite_the_shipped_files():
    """In the package and the tests, DESIGN and REFERENCES are always named by their path in the
    repository (docs/DESIGN.md, docs/REFERENCES.md), never by a bare name or a path outside it."""
    bad = []
    for f in _cited_files():
        if f.suffix != ".py":
            continue
        for i, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            for m in re.finditer(r"\b(DESIGN|REFERENCES)\b", line):
                if line[max(0, m.start() - 5):m.start()] != "docs/" or line[m.end():m.end() + 3] != ".md":
                    bad.append(f"{f.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not bad, "cite docs/DESIGN.md or docs/REFERENCES.md:\n" + "\n".join(bad)


def _links() -> list[tuple[str, str]]:
    out = []
    for f in _markdown_files():
        fenced = False
        for line in f.read_text(encoding="utf-8").splitlines():
            if line.lstrip().startswith("```"):
                fenced = not fenced
                continue
            if not fenced:
                out.extend((str(f.relative_to(ROOT)), t) for t in LINK.findall(line))
    # a link may wrap over two lines: [text\n](target); join each file's text for those
    for f in _markdown_files():
        text = f.read_text(encoding="utf-8")
        for m in re.finditer(r"\]\(\s*([^)\s]+)\s*\)", text):
            out.append((str(f.relative_to(ROOT)), m.group(1)))
    return sorted(set(out))


def _is_relative(target: str) -> bool:
    return not (re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target) or target.startswith("#") or target.startswith("/"))


@pytest.mark.parametrize("where,target", [lt for lt in _links() if _is_relative(lt[1])], ids=lambda v: str(v))
def test_relative_link_resolves(where, target):
    path = target.split("#", 1)[0].split("?", 1)[0]
    resolved = ((ROOT / where).parent / path).resolve()
    assert resolved.exists(), f"{where}: link {target!r} points at {resolved}, which does not exist"
    assert resolved.is_relative_to(ROOT), f"{where}: link {target!r} leaves the repository"


def test_markdown_has_relative_links():
    # the README links its images and the docs; the docs link each other
    targets = {t for _, t in _links()}
    assert {"docs/DESIGN.md", "docs/REFERENCES.md", "REFERENCES.md", "DESIGN.md"} <= targets
