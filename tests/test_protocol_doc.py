"""docs/protocol.md is the normative protocol: every section the repository cites resolves to it.

The references are collected from the code and the documentation (``.py`` and ``.md`` files) with
:data:`REFERENCE`; a reference resolves when docs/protocol.md has a heading with that section number
(``## 4. Calibration``, ``### 2.5 Label noise and chance lines``).  The page must also state its version,
and every module it names must exist, with the functions it says carry each rule.
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROTOCOL = ROOT / "docs" / "protocol.md"
#: Where references are looked for: these folders (recursively) and these top-level files.
SCANNED_FOLDERS = ("benchmark", "baselines", "leaderboard", "spbench", "tests", "tools", "perf", "docs")
SCANNED_FILES = ("README.md",)
SUFFIXES = (".py", ".md")

_NUM = r"\d+(?:\.\d+)?"
#: The page (``docs/protocol.md``, or the older bare word PROTOCOL), then "§3", "v1.1 §2.5",
#: "§1, §4 and §8", "§5-§7", "§5–7" or "§8, v1.1"; the words may
#: be split over lines (a comment's "#" included).
REFERENCE = re.compile(
    rf"(?P<cite>PROTOCOL|docs/protocol\.md)(?:[\s#]+v(?P<version>\d+(?:\.\d+)+))?[\s#]+§\s*(?P<first>{_NUM})"
    rf"(?P<rest>(?:\s*(?:[-–]\s*§?|(?:,|&|\band\b|\bor\b)\s*§)\s*{_NUM})*)"
    rf"(?:,?\s+v(?P<after>\d+(?:\.\d+)+))?"
)
_MORE = re.compile(rf"(?P<sep>[-–]|,|&|and|or)\s*§?\s*(?P<num>{_NUM})")
#: A version cited without a section: "docs/protocol.md v1.1".
VERSION_MENTION = re.compile(r"(?:PROTOCOL|docs/protocol\.md)[\s#]+v(\d+(?:\.\d+)+)")
#: Files that still cite the bare word (a file not in the repository): shrinking, never growing.
BARE_CITATIONS_LEFT = {
    "README.md",  # the lead's
    "docs/api.md",  # generated from the docstrings below
    "benchmark/cli/models.py",
    "benchmark/plugin.py",
    "benchmark/run/__init__.py",
    "benchmark/run/validate.py",
    "benchmark/submission/sealed.py",
    "tests/test_runner.py",
    # output text recorded in scores.json (committed submissions re-score to it byte for byte)
    "benchmark/scoring/score.py",
    "benchmark/hgn/result.py",
}
#: A numbered heading of docs/protocol.md: "## 4. Calibration", "### 2.5 Label noise and chance lines".
SECTION_HEADING = re.compile(rf"^#{{2,3}}\s+(?P<num>{_NUM})\.?\s+\S", re.MULTILINE)
#: A path from the repository root that the page names in backticks.
MODULE_PATH = re.compile(r"^(?:benchmark|baselines|leaderboard|spbench|tools|perf|tests|docs|splits)/[\w./-]*$")
LINK = re.compile(r"\[[^\]]*\]\((?P<target>[^)\s]+)\)")


@dataclass(frozen=True)
class Reference:
    """One cited section: where it was found, the text that cited it and the section number."""

    where: str
    text: str
    section: str
    version: str | None = None


def find_references(text: str, where: str = "<text>") -> list[Reference]:
    """Every section a text cites; a range "§5–7" cites 5, 6 and 7."""
    found = []
    for match in REFERENCE.finditer(text):
        line = text.count("\n", 0, match.start()) + 1
        cited = " ".join(match.group(0).split())
        version = match.group("version") or match.group("after")
        sections = [match.group("first")]
        for more in _MORE.finditer(match.group("rest")):
            start, end = sections[-1], more.group("num")
            if more.group("sep") in "-–" and start.isdigit() and end.isdigit():
                sections.extend(str(k) for k in range(int(start) + 1, int(end) + 1))
            else:
                sections.append(end)
        found.extend(Reference(f"{where}:{line}", cited, s, version) for s in sections)
    return found


def scanned_files() -> list[Path]:
    files = [ROOT / name for name in SCANNED_FILES if (ROOT / name).is_file()]
    for folder in SCANNED_FOLDERS:
        files.extend(p for p in sorted((ROOT / folder).rglob("*")) if p.suffix in SUFFIXES and p.is_file())
    return files


def repository_references() -> list[Reference]:
    refs = []
    for path in scanned_files():
        refs.extend(find_references(path.read_text(encoding="utf-8"), path.relative_to(ROOT).as_posix()))
    return refs


def protocol_sections(text: str) -> list[str]:
    """The section numbers of the page's headings, in order."""
    return [m.group("num") for m in SECTION_HEADING.finditer(text)]


def check_references(refs: list[Reference], sections: list[str]) -> None:
    """AssertionError naming every reference whose section docs/protocol.md lacks."""
    missing = [f"{r.where}: {r.text!r} cites §{r.section}" for r in refs if r.section not in set(sections)]
    assert not missing, "references to sections docs/protocol.md does not have:\n" + "\n".join(missing)


def protocol_version(text: str) -> str:
    match = re.match(r"# .*\(Protocol v(\d+(?:\.\d+)+)\)\n", text)
    assert match, "docs/protocol.md: the title must state the version, as '# … (Protocol vX.Y)'"
    return match.group(1)


def listed_versions(text: str) -> list[str]:
    """The versions of the 'Changes' section, newest first (lines starting '**vX.Y**')."""
    changes = text.split("\n## Changes\n", 1)
    assert len(changes) == 2, "docs/protocol.md has no '## Changes' section"
    return re.findall(r"^\*\*v(\d+(?:\.\d+)+)\*\*", changes[1], re.MULTILINE)


def slug(heading: str) -> str:
    """The anchor Python-Markdown's toc extension (MkDocs) gives a heading; GitHub's agrees for these."""
    value = unicodedata.normalize("NFKD", heading).encode("ascii", "ignore").decode("ascii")
    value = re.sub(r"[^\w\s-]", "", value).strip().lower()
    return re.sub(r"[-\s]+", "-", value)


def anchors(markdown: str) -> set[str]:
    return {slug(h) for h in re.findall(r"^#{1,6}\s+(.+?)\s*#*\s*$", markdown, re.MULTILINE)}


def implemented_in(text: str) -> list[tuple[str, str | None]]:
    """``(path, name)`` of the page's "Implemented in" paragraphs: each backticked name belongs to the
    last path before it (``name`` None for the path itself)."""
    pairs: list[tuple[str, str | None]] = []
    for paragraph in re.split(r"\n\s*\n", text):
        if not paragraph.startswith("Implemented in "):
            continue
        path = None
        for token in re.findall(r"`([^`]+)`", paragraph):
            if "/" in token:
                path = token
                pairs.append((path, None))
            else:
                assert path is not None, f"'Implemented in' names {token!r} before any module: {paragraph[:80]!r}"
                pairs.append((path, token))
    return pairs


def defines(path: Path, name: str) -> bool:
    """Whether ``name`` is a function, class or module-level (or class-level) name in ``path`` (a file,
    or a package folder searched whole)."""
    files = [path] if path.is_file() else sorted(path.rglob("*.py"))
    pattern = re.compile(
        rf"^\s*(?:(?:async\s+)?def|class)\s+{re.escape(name)}\b|^\s*{re.escape(name)}\s*(?::[^=\n]*)?=", re.M
    )
    return any(pattern.search(f.read_text(encoding="utf-8")) for f in files)


@pytest.fixture(scope="module")
def page() -> str:
    assert PROTOCOL.is_file(), "docs/protocol.md is missing: it is the normative protocol"
    return PROTOCOL.read_text(encoding="utf-8")


# --- the reference collector itself ---------------------------------------------------------------------------
_P = "PROTOCOL"  # never written next to "§" in this file, so its own examples are not collected as references
_D = "docs/protocol.md"  # the same for the form the code now cites


@pytest.mark.parametrize(
    ("text", "sections", "version"),
    [
        (f"({_P} §3)", ["3"], None),
        (f"{_P} v1.1 §2.5).", ["2.5"], "1.1"),
        (f"{_P} §1, §4 and §8 for one model", ["1", "4", "8"], None),
        (f"{_P} §2, §8):", ["2", "8"], None),
        (f"{_P} §5-§7", ["5", "6", "7"], None),
        (f"({_P} §5–7)", ["5", "6", "7"], None),
        (f"{_P} §8, v1.1", ["8"], "1.1"),
        (f"{_P} §8 v1.1)", ["8"], "1.1"),
        (f"(paper §6.4–6.6) and {_P} §1, §4; paper §5.2", ["1", "4"], None),
        (f"some grasp types have few unseen types ({_P}\n  §2's label noise)", ["2"], None),
        (f"# checked against {_P}\n# §2.4, instead", ["2.4"], None),
        (f"({_D} §3)", ["3"], None),
        (f"{_D} v1.1 §2.5).", ["2.5"], "1.1"),
        (f"{_D} §5-§7", ["5", "6", "7"], None),
        (f"# checked against {_D}\n# §2.4, instead", ["2.4"], None),
    ],
)
def test_the_collector_reads_every_form_of_reference(text, sections, version):
    refs = find_references(text)
    assert [r.section for r in refs] == sections
    assert {r.version for r in refs} == {version}


def test_a_reference_to_a_missing_section_fails(page):
    sections = protocol_sections(page)
    bad = find_references(f"see {_P} §12, and {_P} §4.9; {_P} §4 exists", "fake.py")
    assert [r.section for r in bad] == ["12", "4.9", "4"]
    with pytest.raises(AssertionError, match=r"fake\.py:1: .*§12(.|\n)*§4\.9"):
        check_references(bad, sections)
    check_references(bad[2:], sections)  # §4 alone resolves


# --- the repository against the page ---------------------------------------------------------------------------
def test_every_protocol_reference_resolves_to_a_section(page):
    refs = repository_references()
    # the issue counted 78 citing comments; far fewer means the collector stopped finding them
    assert len(refs) >= 50, f"only {len(refs)} PROTOCOL references found: is the collector broken?"
    check_references(refs, protocol_sections(page))


def bare_citations(refs: list[Reference]) -> set[str]:
    """The files whose references cite the bare word PROTOCOL (a file the repository does not have)."""
    return {r.where.rsplit(":", 1)[0] for r in refs if r.text.startswith("PROTOCOL")}


def test_references_name_the_file_they_cite():
    refs = find_references(f"see {_P} §4 and {_D} §5", "fake.py")
    assert bare_citations(refs) == {"fake.py"}  # the check can fail
    left = bare_citations(repository_references()) - {"tests/test_protocol_doc.py"}
    assert left <= BARE_CITATIONS_LEFT, (
        f"cite docs/protocol.md, not PROTOCOL: {sorted(left - BARE_CITATIONS_LEFT)} (write 'docs/protocol.md §n')"
    )


def test_the_sections_keep_the_protocols_numbering(page):
    sections = protocol_sections(page)
    top = [s for s in sections if "." not in s]
    assert top == [str(k) for k in range(1, 10)], f"top-level sections out of order or missing: {top}"
    assert [s for s in sections if s.startswith("2.")] == ["2.1", "2.2", "2.3", "2.4", "2.5"]
    assert len(sections) == len(set(sections)), "a section number appears twice"


def test_the_page_states_its_version_and_the_code_cites_known_versions(page):
    version = protocol_version(page)
    versions = listed_versions(page)
    assert versions and versions[0] == version, f"'Changes' must start with the current v{version}: {versions}"
    assert f"**v{version}** (current)" in page
    cited = {r.version for r in repository_references() if r.version}
    for path in scanned_files():
        cited.update(VERSION_MENTION.findall(path.read_text(encoding="utf-8")))
    unknown = sorted(cited - set(versions))
    assert not unknown, f"the code cites protocol versions docs/protocol.md does not list: {unknown}"


def test_every_module_the_page_names_exists(page):
    paths = sorted({t for t in re.findall(r"`([^`\n]+)`", page) if MODULE_PATH.match(t)})
    assert len(paths) >= 30, paths
    missing = [p for p in paths if not (ROOT / p).exists()]
    assert not missing, f"docs/protocol.md names paths that do not exist: {missing}"


def test_every_implemented_in_name_is_defined_where_the_page_says(page):
    pairs = implemented_in(page)
    assert len({p for p, _ in pairs}) >= 25
    wrong = [f"{p}: {n}" for p, n in pairs if n is not None and not defines(ROOT / p, n)]
    assert not wrong, f"docs/protocol.md names functions or constants that are not where it says: {wrong}"


def test_every_section_names_its_implementation(page):
    chunks = re.split(r"^## ", page, flags=re.MULTILINE)
    for chunk in chunks:
        match = re.match(rf"({_NUM})\. ", chunk)
        if match:
            assert "\nImplemented in `" in chunk, f"section {match.group(1)} names no implementing module"


def test_links_resolve(page):
    for target in (m.group("target") for m in LINK.finditer(page)):
        if re.match(r"[a-z]+:", target):
            continue
        file, _, anchor = target.partition("#")
        doc = PROTOCOL if not file else (PROTOCOL.parent / file)
        assert doc.is_file(), f"docs/protocol.md links to {target!r}: no such file"
        if anchor:
            assert anchor in anchors(doc.read_text(encoding="utf-8")), f"docs/protocol.md: no anchor {target!r}"
