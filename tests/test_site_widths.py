"""The committed leaderboard in a real browser at 1400, 1024 and 400 px (issue 24).

On the index, a model page and an HGN pair page: no page is wider than the viewport, no figure's text is
drawn below 11 px at the size it is shown, a table's sticky header stays at the top of its scroll box,
filters and the search box change the HGN table, every link and image resolves, and axe-core reports no
serious or critical accessibility violation.  Screenshots go to ``SPBENCH_SCREENSHOTS`` when set (that is
how ``docs/img/site/`` is made: see ``docs/leaderboard.md``), else to the test's temporary folder.

Skipped, with the reason, where chromium, playwright or axe-core is absent (``.ci/run`` installs all three:
Debian's chromium, playwright from PyPI with no browser download, axe-core from the npm registry).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from urllib.parse import unquote, urlparse
from xml.etree import ElementTree

import pytest

ROOT = Path(__file__).resolve().parents[1]
playwright = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright)")
from tests.test_site_browser import CHROMIUM, FLAGS  # noqa: E402 (one browser setup for the site's browser tests)

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium on this machine (apt-get install chromium)")
WIDTHS = (1400, 1024, 400)
MIN_TEXT_PX = 11.0


def _axe_path() -> Path | None:
    """axe-core's browser bundle: ``$SPBENCH_AXE_JS``, else where ``.ci/run`` installs it."""
    candidates = [
        os.environ.get("SPBENCH_AXE_JS"),
        str(Path.home() / ".cache" / "spbench-axe" / "node_modules" / "axe-core" / "axe.min.js"),
        str(ROOT / "node_modules" / "axe-core" / "axe.min.js"),
    ]
    for candidate in candidates:
        if candidate and Path(candidate).is_file():
            return Path(candidate)
    return None


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    from spbench.leaderboard.build import build_site

    out = tmp_path_factory.mktemp("widths") / "site"
    build_site(ROOT / "submissions", out)
    return out


@pytest.fixture(scope="module")
def browser():
    with playwright.sync_playwright() as p:
        chrome = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
        yield chrome
        chrome.close()


def _pages(site: Path) -> dict[str, Path]:
    pair = sorted((site / "pairs").glob("*.html"))[0]
    return {"index": site / "index.html", "model": site / "submissions" / "grasp-clip.html", "pair": pair}


def _open(browser, path: Path, width: int, *, bypass_csp: bool = False, height: int = 900):
    page = browser.new_page(viewport={"width": width, "height": height}, bypass_csp=bypass_csp)
    problems: list[str] = []
    page.on(
        "console", lambda m: problems.append(f"console {m.type}: {m.text}") if m.type in ("error", "warning") else None
    )
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    page.goto(path.as_uri())
    page.wait_for_load_state("load")
    return page, problems


def _screenshots(tmp_path: Path) -> Path:
    folder = Path(os.environ["SPBENCH_SCREENSHOTS"]) if os.environ.get("SPBENCH_SCREENSHOTS") else tmp_path
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _svg_font_sizes(svg: Path) -> tuple[float, list[float]]:
    """(the SVG's own width in px, the font size of every text element in px)."""
    root = ElementTree.parse(svg).getroot()
    width = float(re.sub(r"[a-z]+$", "", root.get("width", "0")) or 0)
    if root.get("width", "").endswith("pt"):
        width *= 96 / 72
    sizes = []
    for element in root.iter():
        if not element.tag.endswith("text"):
            continue
        size = element.get("font-size")
        style = element.get("style") or ""
        match = re.search(r"font(?:-size)?:[^;]*?([\d.]+)(px|pt)?", style)
        if size is None and match:
            size = match.group(1) + (match.group(2) or "")
        if size is None:
            continue
        value = float(re.sub(r"[a-z]+$", "", size))
        sizes.append(value * (96 / 72) if size.endswith("pt") else value)
    return width, sizes


@pytest.mark.parametrize("width", WIDTHS)
@pytest.mark.parametrize("name", ["index", "model", "pair"])
def test_pages_fit_the_viewport_and_their_figures_are_readable(site, browser, tmp_path, name, width):
    path = _pages(site)[name]
    page, problems = _open(browser, path, width)
    page.screenshot(path=str(_screenshots(tmp_path) / f"{name}-{width}.png"), full_page=False)
    assert problems == []
    overflow = page.evaluate("() => document.documentElement.scrollWidth - window.innerWidth")
    assert overflow <= 0, f"{name} is {overflow} px wider than the {width} px viewport"
    page.eval_on_selector_all("img", "els => els.forEach(e => { e.loading = 'eager'; })")  # lazy ones too
    page.wait_for_function("() => Array.from(document.images).every(i => i.complete)")
    script = (
        "els => els.map(e => [e.getAttribute('src'), e.getBoundingClientRect().width, e.complete && e.naturalWidth])"
    )
    images = page.eval_on_selector_all("img", script)
    small = []
    for src, shown, loaded in images:
        assert loaded, f"{name}: image {src} did not load"
        if not src.endswith(".svg") or shown == 0:
            continue
        svg = (path.parent / unquote(src)).resolve()
        own, sizes = _svg_font_sizes(svg)
        scale = shown / own if own else 1.0
        small += [f"{src}: {s * scale:.1f} px" for s in sizes if s * scale < MIN_TEXT_PX - 0.05]
    assert not small, f"{name} at {width} px: figure text below {MIN_TEXT_PX} px: {small[:5]}"
    page.close()


def test_sticky_header_stays_at_the_top_of_its_scroll_box(site, browser):
    page, problems = _open(browser, site / "index.html", 1024, height=500)  # the main table's box scrolls
    box = page.locator(".table-wrap").first
    box.scroll_into_view_if_needed()
    tops = box.evaluate(
        """wrap => {
            const th = wrap.querySelector('thead th');
            const before = th.getBoundingClientRect().top - wrap.getBoundingClientRect().top;
            wrap.scrollTop = 200;
            const after = th.getBoundingClientRect().top - wrap.getBoundingClientRect().top;
            return [before, after, wrap.scrollHeight > wrap.clientHeight];
        }"""
    )
    before, after, scrolls = tops
    assert abs(before) <= 1 and scrolls
    assert abs(after) <= 1, f"the header moved {after} px after scrolling its table"
    assert problems == []
    page.close()


def test_filters_and_search_change_the_hgn_table(site, browser):
    page, problems = _open(browser, site / "index.html", 1400)
    rows = page.locator("#hgn-pairs tbody tr.pair-row")
    total = rows.count()
    assert total >= 2

    def visible() -> int:
        return sum(rows.nth(i).is_visible() for i in range(total))

    assert visible() == total
    page.fill("#filter-search", "grasp-clip")
    page.wait_for_timeout(100)
    shown = visible()
    assert 0 < shown < total
    for i in range(total):
        if rows.nth(i).is_visible():
            assert "grasp-clip" in rows.nth(i).inner_text()
    assert "q=grasp-clip" in page.url  # the view can be shared
    again, _ = _open(browser, site / "index.html", 1400)
    again.goto(page.url)
    again.wait_for_load_state("load")
    assert sum(again.locator("#hgn-pairs tbody tr.pair-row").nth(i).is_visible() for i in range(total)) == shown
    page.fill("#filter-search", "")
    page.select_option("select[data-filter=source]", "submitted")  # every committed entry is bundled
    page.wait_for_timeout(100)
    assert visible() == 0
    assert problems == []
    page.close()
    again.close()


def test_every_link_and_image_resolves(site):
    """Every href and src of every page of the site names a file of the site (or an anchor on a page)."""
    broken = []
    for page in sorted(site.rglob("*.html")):
        text = page.read_text(encoding="utf-8")
        for ref in re.findall(r'(?:href|src)="([^"]+)"', text):
            url = urlparse(ref)
            if url.scheme in ("http", "https", "mailto") or ref.startswith("#") or ref.startswith("data:"):
                continue
            target = (page.parent / unquote(url.path)).resolve()
            if not target.exists():
                broken.append(f"{page.relative_to(site)} -> {ref}")
    assert not broken, broken[:10]


@pytest.mark.parametrize("name", ["index", "model", "pair"])
def test_no_serious_accessibility_violation(site, browser, name):
    axe = _axe_path()
    if axe is None:
        pytest.skip("axe-core is not installed (npm install --prefix ~/.cache/spbench-axe axe-core@4)")
    page, _ = _open(browser, _pages(site)[name], 1400, bypass_csp=True)  # the pages' CSP allows only their script
    page.add_script_tag(path=str(axe))
    result = page.evaluate("async () => await axe.run(document, {resultTypes: ['violations']})")
    bad = [
        f"{v['id']} ({v['impact']}): {v['help']} — {len(v['nodes'])} node(s), e.g. {v['nodes'][0]['target']}"
        for v in result["violations"]
        if v.get("impact") in ("serious", "critical")
    ]
    assert not bad, "\n".join(bad)
    page.close()
