"""The leaderboard site in a real browser (Debian's chromium, driven by Playwright; no browser download).

Index and a model page at 1400 px and 400 px: no console or CSP errors, the
score columns visible on a narrow screen, sorting by click and by keyboard.
Screenshots go to the test's temporary folder. Skipped, with the reason, where
chromium or playwright is absent (`.ci/run` installs both).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
playwright = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright)")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium on this machine (apt-get install chromium)")

FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    from spbench.leaderboard.build import build_site
    from spbench.submission.make import make_submission
    from tests.test_paired import _run  # three entries on GraspSynth tiny with published predictions

    base = tmp_path_factory.mktemp("browser")
    for name, flip in (("perfect", 0), ("almost", 7), ("worse", 2)):
        make_submission([_run(base / "runs", name, flip)], base / "subs", authors=["A"], licence="MIT")
    build_site(base / "subs", base / "site")
    return base / "site"


@pytest.fixture(scope="module")
def browser():
    with playwright.sync_playwright() as p:
        chrome = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
        yield chrome
        chrome.close()


def _open(browser, url: str, width: int):
    page = browser.new_page(viewport={"width": width, "height": 900})
    problems: list[str] = []
    page.on(
        "console", lambda m: problems.append(f"console {m.type}: {m.text}") if m.type in ("error", "warning") else None
    )
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    page.goto(url)
    page.wait_for_load_state("load")
    return page, problems


def _column(page, table_id: str, col: int) -> list[str]:
    script = f"rows => rows.map(r => r.cells[{col}].textContent.trim())"
    return page.eval_on_selector_all(f"#{table_id} tbody tr", script)


@pytest.mark.parametrize("width", [1400, 400])
def test_index_renders_without_errors_and_keeps_scores_visible(site, browser, tmp_path, width):
    page, problems = _open(browser, (site / "index.html").as_uri(), width)
    page.screenshot(path=str(tmp_path / f"index-{width}.png"), full_page=True)
    assert problems == []
    table = page.locator("table.board").first
    assert table.is_visible()
    header = page.locator("table.board thead th").filter(has_text="SP accuracy").first
    box = header.bounding_box()
    assert box is not None and box["x"] + box["width"] / 2 < width  # the SP column is on screen
    if width == 400:
        assert not page.locator("table.board thead th.col-extra").first.is_visible()
    page.close()


def test_sorting_by_click_and_keyboard(site, browser):
    page, problems = _open(browser, (site / "index.html").as_uri(), 1400)
    table_id = page.eval_on_selector("table.board", "t => t.id")
    names = lambda: [n.split()[0] for n in _column(page, table_id, 1)]  # noqa: E731
    assert names() == ["perfect", "almost", "worse"]  # ranked
    sp = page.locator(f"#{table_id} thead th").filter(has_text="SP accuracy")
    sp.click()  # data-first="desc": best first
    assert names() == ["perfect", "almost", "worse"]
    sp.click()
    assert names() == ["worse", "almost", "perfect"]
    assert sp.get_attribute("aria-sort") == "ascending"
    model = page.locator(f"#{table_id} thead th").filter(has_text="Model")
    model.focus()
    page.keyboard.press("Enter")
    assert names() == sorted(names()) and model.get_attribute("aria-sort") == "ascending"
    assert problems == []
    page.close()


@pytest.mark.parametrize("width", [1400, 400])
def test_model_page_renders_without_errors_or_sideways_scroll(site, browser, tmp_path, width):
    page, problems = _open(browser, (site / "submissions" / "almost.html").as_uri(), width)
    page.screenshot(path=str(tmp_path / f"model-{width}.png"), full_page=True)
    assert problems == []
    assert "almost" in page.locator("h1").inner_text()
    overflow = page.evaluate("() => document.documentElement.scrollWidth - document.documentElement.clientWidth")
    assert overflow <= 1
    page.close()


def test_filters_narrow_every_table_and_work_by_keyboard(site, browser):
    page, problems = _open(browser, (site / "index.html").as_uri(), 1400)
    assert page.locator("#filters").is_visible()  # shown by the script (hidden without it)
    rows = page.locator("table.board tbody tr[data-role]")
    total = rows.count()
    assert total >= 3

    def visible() -> int:
        return sum(rows.nth(i).is_visible() for i in range(total))

    page.select_option("select[data-filter=role]", "cloud")  # the fixture has edge entries only
    assert visible() == 0 and "0 of" in page.locator(".filter-count").inner_text()
    page.select_option("select[data-filter=role]", "edge")
    assert visible() == total
    source = page.locator("select[data-filter=source]")
    source.focus()
    page.keyboard.press("ArrowDown")  # all -> bundled baselines (none in the fixture)
    page.keyboard.press("Enter")
    assert source.input_value() == "bundled" and visible() == 0
    page.select_option("select[data-filter=source]", "")
    assert visible() == total and problems == []
    page.close()


@pytest.fixture(scope="module")
def pair_site(tmp_path_factory) -> Path:
    from spbench.leaderboard.build import build_site
    from spbench.leaderboard.pairs import compute_pairs
    from spbench.submission.checks import load_submissions
    from spbench.submission.make import make_submission
    from tests.test_pairs import _run  # an edge and a cloud entry on GraspSynth tiny

    base = tmp_path_factory.mktemp("browser-pairs")
    for name, role, strength in (("edgy", "edge", 0.8), ("cloudy", "cloud", 2.5)):
        make_submission([_run(base / "runs", name, role, strength)], base / "subs", authors=["A"], licence="MIT")
    compute_pairs(load_submissions(base / "subs"), base / "subs", echo=lambda *_: None)
    build_site(base / "subs", base / "site")
    return base / "site"


@pytest.mark.parametrize("width", [1400, 400])
def test_pair_page_shows_its_numbers_and_the_papers_figures(pair_site, browser, tmp_path, width):
    page, problems = _open(browser, (pair_site / "index.html").as_uri(), width)
    page.locator("#hgn-pairs a.pair-link").first.click()  # from the HGN table to the pair's page
    page.wait_for_load_state("load")
    page.screenshot(path=str(tmp_path / f"pair-{width}.png"), full_page=True)
    assert "edgy" in page.locator("h1").inner_text() and "cloudy" in page.locator("h1").inner_text()
    rows = page.locator("#pair-seeds tbody tr")
    assert rows.count() == 2  # seed0 x (raw, temperature)
    figures = page.locator("figure img")
    assert figures.count() == 7
    for i in range(figures.count()):
        img = figures.nth(i)
        img.scroll_into_view_if_needed()
        assert img.evaluate("i => i.complete && i.naturalWidth > 0"), img.get_attribute("src")
        assert img.get_attribute("alt")
    assert page.locator("figcaption").first.inner_text().startswith("Fig. 17")
    overflow = page.evaluate("() => document.documentElement.scrollWidth - document.documentElement.clientWidth")
    assert overflow <= 1
    assert problems == []
    page.close()
