"""The leaderboard site's pages at the HTML level (no browser): the HGN table (one row per pair, references,
Pareto and degenerate flags, filters), the evidence links of every page, and deterministic bytes.

The module builds the committed submissions twice (once from a copy, ~25 s each) and compares the two
trees by SHA-256; the other tests read the first build.
"""

from __future__ import annotations

import csv
import hashlib
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "submissions"


def _n_pairs() -> int:
    """Edge entries × cloud entries among the committed submissions (a pair per edge-cloud combination)."""
    import yaml

    roles = [
        yaml.safe_load(p.read_text(encoding="utf-8"))["model"]["roles"] for p in COMMITTED.glob("*/submission.yaml")
    ]
    return sum("edge" in r for r in roles) * sum("cloud" in r for r in roles)


#: 11 edge entries × 2 cloud entries (attribute-bottleneck, label-semantics)
N_PAIRS = _n_pairs()


def _tree(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def sites(tmp_path_factory) -> tuple[Path, Path]:
    from spbench.leaderboard.build import build_site

    base = tmp_path_factory.mktemp("site-pages")
    build_site(COMMITTED, base / "site", jobs=2)
    copy = base / "copy"
    shutil.copytree(COMMITTED, copy)
    build_site(copy, base / "again", jobs=2)
    return base / "site", base / "again"


@pytest.fixture(scope="module")
def site(sites) -> Path:
    return sites[0]


@pytest.fixture(scope="module")
def index(site) -> str:
    return (site / "index.html").read_text(encoding="utf-8")


def _hgn_tbody(index: str) -> str:
    start = index.index('id="hgn-pairs"')
    return index[index.index("<tbody>", start) : index.index("</tbody>", start)]


def _rows(tbody: str, cls: str) -> list[str]:
    return re.findall(rf'<tr class="[^"]*\b{cls}\b[^"]*"[^>]*>.*?</tr>', tbody, re.DOTALL)


# ------------------------------------------------------------------ the HGN table


def test_hgn_table_has_one_row_per_pair_by_default(site, index):
    tbody = _hgn_tbody(index)
    lead = _rows(tbody, "pair-row")
    every = list(csv.DictReader((site / "hgn_pairs.csv").open(encoding="utf-8")))
    pairs = sorted({r["pair"] for r in every})
    assert len(lead) == len(pairs) == N_PAIRS == 22
    names = [re.search(r'data-pair="([^"]+)"', r).group(1) for r in lead]
    assert sorted(names) == pairs  # each pair once
    # the other calibrators follow their pair, hidden by CSS until the toggle is on (no script needed)
    others = _rows(tbody, "calibrator-row")
    assert len(others) == len(every) - len(pairs) and all("data-follows=" in r for r in others)
    css = (site / "static" / "style.css").read_text(encoding="utf-8")
    assert "table.board tr.follow { display: none; }" in css
    assert "input.toggle:checked ~ .table-wrap tr.follow { display: table-row; }" in css
    assert 'id="hgn-all"' in index and 'for="hgn-all"' in index


def test_hgn_chosen_calibrator_and_csv_columns(site, index):
    rows = list(csv.DictReader((site / "hgn_pairs.csv").open(encoding="utf-8")))
    assert len(rows) > N_PAIRS * 3  # every (pair, calibrator) row stays in the CSV
    for column in ("chosen", "pareto", "degenerate", "best_within_50ms", "best_within_150ms"):
        assert column in rows[0], column
    by_pair: dict[str, list[dict]] = {}
    for r in rows:
        by_pair.setdefault(r["pair"], []).append(r)
    for name, items in by_pair.items():
        chosen = [r for r in items if r["chosen"] == "True"]
        assert len(chosen) == 1, name
        # the rule: lowest UUI at the selected θ on seen validation
        best = min(float(r["uui_val_selected"]) for r in items)
        assert float(chosen[0]["uui_val_selected"]) <= best + 1e-6
        lead = re.search(rf'<tr class="pair-row[^"]*" data-pair="{re.escape(name)}".*?</tr>', index, re.DOTALL).group(0)
        assert f'{chosen[0]["calibrator"]} <span class="sub">chosen' in lead
        for r in items:
            b50, b150 = float(r["best_within_50ms"]), float(r["best_within_150ms"])
            assert 0 <= b50 <= b150 <= 1  # a looser budget never does worse


def test_hgn_reference_rows(index):
    tbody = _hgn_tbody(index)
    refs = _rows(tbody, "reference-row")
    assert len(refs) == 2 * N_PAIRS
    assert sum('<span class="badge reference">edge-only</span>' in r for r in refs) == N_PAIRS
    assert sum('<span class="badge reference">cloud-only</span>' in r for r in refs) == N_PAIRS
    # a reference row follows its pair and carries its accuracy and latency
    assert all(re.search(r'data-value="0\.\d+"', r) for r in refs)


def test_hgn_pareto_and_degenerate_flags(site, index):
    from spbench.leaderboard.pairs import degenerate_kind

    assert degenerate_kind(0.99) == "cloud-only" and degenerate_kind(0.01) == "edge-only"
    assert degenerate_kind(0.5) == "" and degenerate_kind(float("nan")) == ""
    rows = [r for r in csv.DictReader((site / "hgn_pairs.csv").open(encoding="utf-8")) if r["chosen"] == "True"]
    front = [r for r in rows if r["pareto"] == "True"]
    assert front
    for r in front:  # no chosen row dominates a front row
        acc, ms = float(r["selected_accuracy"]), float(r["mean_latency_ms"])
        assert not any(
            float(o["selected_accuracy"]) >= acc
            and float(o["mean_latency_ms"]) <= ms
            and (float(o["selected_accuracy"]) > acc or float(o["mean_latency_ms"]) < ms)
            for o in rows
            if o is not r
        )
    degenerate = {r["pair"]: r["degenerate"] for r in rows if r["degenerate"]}
    assert "uniform+attribute-bottleneck" in degenerate  # uniform + cloud is cloud-only at ~255 ms
    assert degenerate["uniform+attribute-bottleneck"] == "cloud-only"
    lead = _rows(_hgn_tbody(index), "pair-row")
    flags = [bool(re.search(r'data-degenerate="[a-z-]+"', r)) for r in lead]
    assert flags == sorted(flags)  # by default every real trade-off comes before every degenerate pair
    assert all("in disguise</span>" in r for r, f in zip(lead, flags, strict=True) if f)
    assert sum('<span class="badge pareto"' in r for r in lead) == len(front)
    assert "degenerate-last" in index  # the sort key the script honours, said in the caption
    assert "come after the real trade-offs whichever column you sort by" in index
    script = (ROOT / "leaderboard" / "static" / "sort.js").read_text(encoding="utf-8")
    assert "degenerate-last" in script and "data-follows" in script


def test_filters_and_search_cover_every_table_the_hgn_table_included(index):
    assert 'id="filters"' in index and "data-search-box" in index
    lead = _rows(_hgn_tbody(index), "pair-row")
    for row in lead:
        for attr in ("data-role", "data-focus", "data-depth", "data-pretraining", "data-source", "data-search"):
            assert f'{attr}="' in row, attr
    main = index[index.index('<table class="board sortable ranked"') :]
    assert "data-search=" in main.split("</table>")[0]
    script = (ROOT / "leaderboard" / "static" / "sort.js").read_text(encoding="utf-8")
    assert "URLSearchParams" in script and "replaceState" in script  # the address keeps the filters
    # no bundled entry is "not declared" any more
    assert 'data-pretraining="unknown"' not in index


def test_ties_are_explained_where_they_appear(index):
    assert 'class="tie-note"' in index
    assert "Ranks come from paired bootstrap differences" in index
    assert re.search(r'<td class="num rank priority-1 tied"[^>]* title="tied with [^"]+"', index)


# ------------------------------------------------------------------ evidence


def test_model_page_has_reproduce_command_and_downloads(site):
    page = (site / "submissions" / "grasp-clip.html").read_text(encoding="utf-8")
    assert "spbench leaderboard reproduce grasp-clip" in page
    assert 'href="grasp-clip/seed0/predictions.parquet"' in page
    copied = site / "submissions" / "grasp-clip" / "seed0" / "predictions.parquet"
    original = COMMITTED / "grasp-clip" / "seed0" / "predictions.parquet"
    assert copied.read_bytes() == original.read_bytes()
    assert 'href="../pairs/grasp-clip%2Battribute-bottleneck.html"' in page
    assert 'href="../hgn_pairs.csv"' in page


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.targets: list[str] = []

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name in ("href", "src") and value:
                self.targets.append(value)


def test_every_link_of_every_page_resolves_in_the_site(site):
    pages = sorted(site.rglob("*.html"))
    assert len(pages) > 20
    checked = 0
    for page in pages:
        parser = _Links()
        parser.feed(page.read_text(encoding="utf-8"))
        for target in parser.targets:
            parts = urlsplit(target)
            assert not parts.scheme and not parts.netloc, f"{page}: external link {target}"
            if not parts.path:
                continue  # "#anchor"
            path = (page.parent / unquote(parts.path)).resolve()
            assert path.is_file(), f"{page.relative_to(site)}: {target} does not exist"
            assert site.resolve() in path.parents, f"{page}: {target} leaves the site"
            checked += 1
    assert checked > 100


def test_header_links_the_documents(site, index):
    for name in ("docs/protocol.md", "docs/submitting.md", "docs/leaderboard.md"):
        assert f'href="{name}"' in index and (site / name).is_file()
    assert (site / "docs" / "submitting.md").read_text(encoding="utf-8") == (COMMITTED / "README.md").read_text(
        encoding="utf-8"
    )


# ------------------------------------------------------------------ determinism


def test_site_has_no_build_date(site, index):
    import json

    import yaml

    newest = max(yaml.safe_load(p.read_text(encoding="utf-8"))["date"] for p in COMMITTED.glob("*/submission.yaml"))
    assert f"data as of {newest.isoformat()}" in index
    assert json.loads((site / "leaderboard.json").read_text())["built_on"] == newest.isoformat()


def test_building_twice_gives_identical_bytes(sites):
    first, second = (_tree(s) for s in sites)
    assert first.keys() == second.keys()
    different = sorted(k for k in first if first[k] != second[k])
    assert different == [], different
