"""The documentation site (mkdocs.yml) builds strictly, offline, and fetches nothing from outside."""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


def _installed(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # a parent package is missing
        return False


pytestmark = pytest.mark.skipif(
    not (_installed("mkdocs") and _installed("mkdocstrings") and _installed("mkdocstrings_handlers.python")),
    reason="the docs tools are not installed: python -m pip install -e '.[docs]' (mkdocs, mkdocstrings[python])",
)

EXTERNAL = re.compile(r"^\s*(?:[a-z][a-z0-9+.-]*:)?//", re.IGNORECASE)  # http://, https://, //host
CSS_URL = re.compile(r"""(?:@import\s+|url\()\s*['"]?([^'")\s;]+)""", re.IGNORECASE)


def nav_pages(nav) -> list[str]:
    """The Markdown files named in mkdocs.yml's nav, in order (nested sections included)."""
    pages: list[str] = []
    for item in nav:
        value = next(iter(item.values())) if isinstance(item, dict) else item
        if isinstance(value, list):
            pages.extend(nav_pages(value))
        elif isinstance(value, str) and value.endswith(".md"):
            pages.append(value)
    return pages


class Resources(HTMLParser):
    """What a page loads: script sources, linked stylesheets / fonts / icons, images, frames, inline CSS."""

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[tuple[str, str]] = []
        self._in_style = False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "script" and attrs.get("src"):
            self.urls.append(("script", attrs["src"]))
        elif tag == "link" and attrs.get("href") and (attrs.get("rel") or "") not in ("canonical", "alternate"):
            self.urls.append((f"link rel={attrs.get('rel')}", attrs["href"]))
        elif tag in ("img", "iframe", "source", "audio", "video", "embed") and attrs.get("src"):
            self.urls.append((tag, attrs["src"]))
        elif tag == "object" and attrs.get("data"):
            self.urls.append((tag, attrs["data"]))
        self._in_style = tag == "style"
        if attrs.get("style"):
            self.urls.extend(("style attribute", u) for u in CSS_URL.findall(attrs["style"]))

    def handle_endtag(self, tag):
        self._in_style = False

    def handle_data(self, data):
        if self._in_style:
            self.urls.extend(("style", u) for u in CSS_URL.findall(data))


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site-docs")
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"mkdocs build --strict failed (exit {proc.returncode}):\n{log}"
    assert "WARNING" not in log, log
    return out


def test_every_nav_page_is_built(site):
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    pages = nav_pages(config["nav"])
    assert "index.md" in pages and "protocol.md" in pages and "reference/index.md" in pages
    for page in pages:
        built = site / (page[: -len(".md")] + ".html")  # use_directory_urls: false
        assert built.is_file(), f"{page} is in the nav but {built.relative_to(site)} was not built"
        assert "<h1" in built.read_text(encoding="utf-8"), f"{built.relative_to(site)} has no title"
    api = (site / "reference" / "api.html").read_text(encoding="utf-8")
    assert 'id="spbench.api.score_files"' in api, "mkdocstrings rendered no API entries"
    # tools/griffe_rst.py turned the docstrings' Sphinx roles into links / code and >>> into a code block
    assert ":func:" not in api and 'href="#spbench.api.score_files"' in api
    assert '<span class="gp">&gt;&gt;&gt; </span>' in api


def test_search_index_exists(site):
    index = json.loads((site / "search" / "search_index.json").read_text(encoding="utf-8"))
    locations = {doc["location"].split("#", 1)[0] for doc in index["docs"]}
    assert {"index.html", "scoring.html", "reference/api.html"} <= locations
    assert (site / "search" / "lunr.js").is_file() and (site / "search" / "worker.js").is_file()


def test_no_external_resources(site):
    external = []
    for page in sorted(site.rglob("*.html")):
        parser = Resources()
        parser.feed(page.read_text(encoding="utf-8"))
        external += [f"{page.relative_to(site)}: {kind} {url}" for kind, url in parser.urls if EXTERNAL.match(url)]
    for sheet in sorted(site.rglob("*.css")):
        urls = CSS_URL.findall(sheet.read_text(encoding="utf-8", errors="replace"))
        external += [f"{sheet.relative_to(site)}: url {url}" for url in urls if EXTERNAL.match(url)]
    assert not external, "the site loads resources from outside:\n" + "\n".join(external)
