"""Issue 24's metadata on the site: every bundled entry's training budget (model page and leaderboard.json),
the optional source-repository link (header and a bundled baseline's module), and the three verification
tiers on every model page, sealed included ("not run": no sealed draw exists yet)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "submissions"
SEALED = "sealed</strong>: not run (no sealed draw of the unseen test scenes exists yet"
URL = "https://github.com/example/spbench"


def _committed() -> dict[str, dict]:
    return {
        p.parent.name: yaml.safe_load(p.read_text(encoding="utf-8"))
        for p in sorted(COMMITTED.glob("*/submission.yaml"))
    }


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    from spbench.leaderboard.build import build_site

    out = tmp_path_factory.mktemp("site-metadata") / "site"
    build_site(COMMITTED, out, jobs=2)
    return out


@pytest.fixture(scope="module")
def linked(tmp_path_factory) -> Path:
    """Two bundled entries (one HGN pair) built with a repository URL."""
    from spbench.leaderboard.build import build_site

    base = tmp_path_factory.mktemp("site-repository")
    for name in ("efficientnet-lite0-probe", "attribute-bottleneck"):
        shutil.copytree(COMMITTED / name, base / "submissions" / name)
    build_site(base / "submissions", base / "site", jobs=2, repository_url=URL + "/")
    return base / "site"


# ------------------------------------------------------------------ training budget


def test_every_bundled_entry_declares_its_training_budget():
    from spbench.submission.ledger import BUNDLED_ENTRIES

    committed = _committed()
    assert set(committed) == BUNDLED_ENTRIES
    for name, raw in committed.items():
        budget = raw["model"].get("training_budget")
        assert isinstance(budget, str) and budget.strip(), name
    assert committed["uniform"]["model"]["training_budget"] == "none (no training)"
    for name in ("colour-histogram", "efficientnet-lite0-probe", "attribute-bottleneck"):
        assert committed[name]["model"]["training_budget"].startswith("fitted: "), name
    for name in ("grasp-vit", "grasp-clip", "grasp-effnet", "grasp-yolo"):
        budget = committed[name]["model"]["training_budget"]
        assert re.search(r"\d+ epochs, batch \d+, Adam", budget) and " px" in budget, (name, budget)


def test_committed_training_budget_is_what_the_plugins_declare():
    """The same words in submission.yaml and in each plugin's metadata (what `spbench submit` copies)."""
    from spbench import baselines
    from spbench.run.registry import load_object

    for name, raw in _committed().items():
        try:
            target = load_object(baselines.REGISTRY[name])
        except ImportError as exc:  # an optional extra (torch, ultralytics) missing here
            pytest.skip(f"{name}: {exc}")
        assert raw["model"]["training_budget"] == target.metadata.training_budget, name


def test_default_instances_declare_the_class_budget():
    """A model built with its defaults (as the committed runs were) declares the class's budget."""
    from spbench.baselines.colour_histogram import ColourHistogramModel
    from spbench.baselines.uniform import UniformModel

    assert UniformModel().metadata.training_budget == "none (no training)"
    assert ColourHistogramModel().metadata.training_budget == ColourHistogramModel.metadata.training_budget
    assert "C 2" in ColourHistogramModel(C=2.0).metadata.training_budget


def test_training_budget_is_one_optional_line():
    from spbench.plugin import ModelDeclaration
    from spbench.submission.meta import meta_problems

    assert ModelDeclaration(parameters=1, roles=("edge",)).training_budget is None
    for bad in ("", "  ", "two\nlines"):
        with pytest.raises(ValueError, match="one non-empty line"):
            ModelDeclaration(parameters=1, roles=("edge",), training_budget=bad)
    raw = dict(_committed()["uniform"])
    meta, problems = meta_problems({**raw, "model": {**raw["model"], "training_budget": 3}}, source="s")
    assert meta is None and any("training_budget" in p for p in problems)


def test_submit_copies_the_training_budget_from_the_run():
    from dataclasses import replace

    from spbench.submission.make import _MODEL_FIELDS, _merged_model, read_run_input

    assert "training_budget" in _MODEL_FIELDS
    run = read_run_input(COMMITTED / "uniform" / "seed0")
    merged = _merged_model([replace(run, model={**run.model, "training_budget": "none (no training)"})])
    assert merged["training_budget"] == "none (no training)"


def test_model_pages_and_json_show_the_training_budget(site):
    from markupsafe import escape

    document = json.loads((site / "leaderboard.json").read_text(encoding="utf-8"))
    for name, raw in _committed().items():
        budget = raw["model"]["training_budget"]
        page = (site / "submissions" / f"{name}.html").read_text(encoding="utf-8")
        assert f'<dt>Training budget</dt><dd class="training-budget">{escape(budget)}</dd>' in page, name
        assert document["submissions"][name]["model"]["training_budget"] == budget


# ------------------------------------------------------------------ verification tiers


def test_every_model_page_shows_the_three_tiers_sealed_not_run(site):
    pages = sorted((site / "submissions").glob("*.html"))
    assert len(pages) == len(_committed())
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert "<strong>re-scored</strong>: yes" in text, page.name
        assert re.search(r"<strong>reproduced</strong>: (yes, by the maintainer|no: self-reported)", text), page.name
        assert SEALED in text and '<a href="../docs/leaderboard.md">docs/leaderboard.md</a>' in text, page.name
    assert "Sealed: not run yet." in (ROOT / "docs" / "leaderboard.md").read_text(encoding="utf-8")


# ------------------------------------------------------------------ repository link


def test_without_a_repository_url_there_is_no_link(site):
    for page in [site / "index.html", *sorted((site / "submissions").glob("*.html")), *(site / "pairs").glob("*.html")]:
        text = page.read_text(encoding="utf-8")
        assert 'class="repository"' not in text and "/blob/HEAD/" not in text, page.name
    page = (site / "submissions" / "efficientnet-lite0-probe.html").read_text(encoding="utf-8")
    assert "bundled baseline: <code>baselines/efficientnet_probe.py</code>" in page


def test_a_repository_url_links_the_header_and_the_module(linked):
    pages = [
        linked / "index.html",
        *sorted((linked / "submissions").glob("*.html")),
        *(linked / "pairs").glob("*.html"),
    ]
    assert len(pages) == 4  # index, two model pages, one pair page
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert f'<a class="repository" href="{URL}" rel="noopener"' in text, page.name
    for name, module in (
        ("efficientnet-lite0-probe", "baselines/efficientnet_probe.py"),
        ("attribute-bottleneck", "baselines/attribute_bottleneck.py"),
    ):
        assert (ROOT / module).is_file()
        text = (linked / "submissions" / f"{name}.html").read_text(encoding="utf-8")
        assert f'<a href="{URL}/blob/HEAD/{module}" rel="noopener"><code>{module}</code></a>' in text, name
    # the URL is a link on the pages only, not data
    assert URL not in (linked / "leaderboard.json").read_text(encoding="utf-8")
    assert URL not in (linked / "leaderboard.csv").read_text(encoding="utf-8")


def test_a_bundled_source_is_text_or_a_link():
    from spbench.leaderboard.build import bundled_source
    from spbench.submission.meta import SubmissionMeta

    meta = SubmissionMeta(**_committed()["uniform"])
    assert bundled_source(meta) == {"module": "baselines/uniform.py", "href": None}
    assert bundled_source(meta, URL)["href"] == f"{URL}/blob/HEAD/baselines/uniform.py"


@pytest.mark.parametrize(
    "url", ["ftp://example.org/spbench", "javascript:alert(1)", "github.com/x/spbench", "https://", "https://a b"]
)
def test_an_invalid_repository_url_is_refused_in_one_line(url, tmp_path, capsys):
    from spbench.cli import main

    out = tmp_path / "site"
    code = main(["leaderboard", "build", "--submissions", str(COMMITTED), "--out", str(out), "--repository-url", url])
    err = capsys.readouterr().err.strip()
    assert code == 2 and not out.exists()
    assert err.count("\n") == 0 and err.startswith("error: --repository-url ") and "http:// or https://" in err


def test_the_api_names_the_keyword(tmp_path):
    import spbench
    from spbench.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=r"^repository_url 'ftp://x'"):
        spbench.build_leaderboard(COMMITTED, tmp_path / "site", spbench.LeaderboardConfig(repository_url="ftp://x"))
    assert not (tmp_path / "site").exists()


def test_trained_baselines_describe_their_budget_options():
    """The declared budget follows the options: another budget, other epochs, a checkpoint that is only loaded."""
    from spbench.baselines import grasp_yolo, paper_models

    vit = paper_models.GraspViT.DEFAULTS
    assert paper_models.training_budget("grasp-vit", {"budget": "cpu"}, vit["cpu"]) == (
        "20 epochs, batch 64, Adam 1e-3 with cosine decay, label smoothing 0.1, 128 px; "
        f"cpu budget: {paper_models.CPU_COST['grasp-vit']} min per split seed on 2 CPU cores"
    )
    paper = paper_models.training_budget("grasp-vit-plus", {"budget": "paper"}, vit["paper"])
    assert paper.startswith("400 epochs, batch 64, Adam 1e-4") and paper.endswith("paper budget, meant for a GPU")
    assert "CPU min" not in paper_models.training_budget("grasp-vit", {"budget": "cpu", "epochs": 5}, vit["cpu"])
    loaded = paper_models.training_budget("grasp-vit", {}, vit["cpu"], checkpoint="/x/ckpt.pt")
    assert loaded == "none here: fit loads the trained checkpoint ckpt.pt"
    assert grasp_yolo.training_budget("cpu", 14, 16, 128, 1e-3) == (
        "14 epochs, batch 16, Adam lr0 1e-3 with cosine decay, 128 px, mosaic off; "
        f"cpu budget: {grasp_yolo.CPU_COST} min per split seed on 2 CPU cores"
    )
    assert grasp_yolo.training_budget("cpu", 12, 16, 64, 1e-3) == (
        "12 epochs, batch 16, Adam lr0 1e-3 with cosine decay, 64 px, mosaic off"
    )
    assert grasp_yolo.training_budget("paper", 400, 64, None, 1e-3).endswith(
        "native px, mosaic on; paper budget, meant for a GPU"
    )
