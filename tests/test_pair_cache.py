"""The persistent pair cache (leaderboard/pair_cache.py): a warm build analyses no pair and writes the same
bytes as a cold one; changed predictions, a tampered file and SPBENCH_RESCORE_CACHE=0 each mean the pair
is computed again.

Two committed entries (colour-histogram, edge; attribute-bottleneck, cloud: one pair of 3 seeds) are copied
into a temporary folder, with $SPBENCH_CACHE there too.
"""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import pandas as pd
import pytest

from spbench.leaderboard import pair_cache

ROOT = Path(__file__).resolve().parents[1]
EDGE, CLOUD = "colour-histogram", "attribute-bottleneck"


def _page_files(site: Path) -> dict[str, bytes]:
    files = [site / "hgn_pairs.csv", *sorted(site.glob("pairs/*.html")), *sorted(site.glob("pairs/*/*.svg"))]
    return {str(p.relative_to(site)): p.read_bytes() for p in files}


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    base = tmp_path_factory.mktemp("pair-cache")
    subs = base / "subs"
    for name in (EDGE, CLOUD):
        shutil.copytree(ROOT / "submissions" / name, subs / name)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SPBENCH_CACHE", str(base / "cache"))
        mp.setenv("SPBENCH_RESCORE_CACHE", "1")
        mp.setenv("TQDM_DISABLE", "1")
        yield base, subs


@pytest.fixture
def analyses(monkeypatch):
    """The number of pair analyses run in this process (jobs=1 and one pair: no worker process)."""
    import spbench.leaderboard.build as build

    calls: list[str] = []
    original = build.analyse_pair

    def counted(edge, cloud, **kwargs):
        calls.append(f"{edge.name}+{cloud.name}")
        return original(edge, cloud, **kwargs)

    monkeypatch.setattr(build, "analyse_pair", counted)
    return calls


@pytest.fixture(scope="module")
def builds(workspace):
    """A cold build (empty pair cache), a warm one and one with the caches off, with their analysis counts."""
    import spbench.leaderboard.build as build

    base, subs = workspace
    out, counts = {}, {}
    original = build.analyse_pair
    with pytest.MonkeyPatch.context() as mp:
        for state in ("cold", "warm", "off"):
            calls: list[str] = []

            def counted(edge, cloud, _calls=calls, **kwargs):
                _calls.append(edge.name)
                return original(edge, cloud, **kwargs)

            mp.setattr(build, "analyse_pair", counted)
            if state == "off":
                mp.setenv("SPBENCH_RESCORE_CACHE", "0")
                mp.setenv("SPBENCH_CACHE", str(base / "cache-off"))
            build.build_site(subs, base / state, jobs=1)
            out[state], counts[state] = base / state, len(calls)
    return out, counts


def test_warm_build_analyses_no_pair_and_writes_the_same_bytes(builds):
    sites, counts = builds
    assert counts == {"cold": 1, "warm": 0, "off": 1}
    cold, warm, off = (_page_files(sites[s]) for s in ("cold", "warm", "off"))
    assert len([n for n in cold if n.endswith(".svg")]) == 7 and f"pairs/{EDGE}+{CLOUD}.html" in cold
    assert cold == warm  # hgn_pairs.csv, the pair page and its figures, byte for byte
    assert cold == off  # and the same as a build that never touches the cache


def test_the_cache_off_writes_nothing(workspace, builds):
    base, _ = workspace
    assert not (base / "cache-off" / "pairs").exists()
    files = list((base / "cache" / "pairs").glob("*.json"))
    assert len(files) == 1 and files[0] == pair_cache.cache_file(EDGE, CLOUD)
    document = json.loads(files[0].read_text(encoding="utf-8"))
    assert document["format"] == pair_cache.CACHE_FORMAT
    assert set(document["content"]) == {"edge", "cloud", "seeds", "latency", "split_hashes", "figures"}
    assert [s["seed"] for s in document["key"]["seeds"]] == ["seed0", "seed1", "seed2"]


@pytest.fixture(scope="module")
def submissions(workspace, builds):
    """The two entries as validated once (the tests below rewrite predictions files after this)."""
    from spbench.submission.checks import check_submissions

    _, subs = workspace
    found, refused = check_submissions(subs, jobs=1)
    assert not refused
    return found


def _pages(drawn) -> list:
    return [(pair.name, json.dumps(pair.seeds, sort_keys=True), pair.latency, svgs) for pair, svgs in drawn]


def test_site_pairs_attaches_the_current_declarations_and_path(submissions, analyses):
    from spbench.leaderboard.build import site_pairs

    [(pair, svgs)] = site_pairs(submissions, jobs=1)
    assert analyses == []
    edge = next(s for s in submissions if s.name == EDGE)
    assert pair.path == Path(edge.path).parent / ".hgn-pairs" / f"{EDGE}+{CLOUD}"
    assert pair.declared_by == () and pair.declared_calibrators == ()
    assert [stem for stem, _ in svgs][0] == "fig17_routing_metrics_test"


@pytest.mark.parametrize("role", ["edge", "cloud"])
def test_changed_predictions_are_a_miss(submissions, analyses, role):
    """Other bytes in either entry's predictions (the same numbers, rewritten): the pair is analysed again."""
    from spbench.leaderboard.build import site_pairs

    before = _pages(site_pairs(submissions, jobs=1))
    assert analyses == []
    entry = next(s for s in submissions if s.name == (EDGE if role == "edge" else CLOUD))
    target = Path(entry.path) / "seed1" / "predictions.parquet"
    frame = pd.read_parquet(target)
    frame.to_parquet(target, index=False, compression="gzip" if role == "edge" else "zstd")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a stale entry is an ordinary miss: no warning
        after = _pages(site_pairs(submissions, jobs=1))
    assert analyses == [f"{EDGE}+{CLOUD}"]
    assert after == before
    site_pairs(submissions, jobs=1)  # written again: the next build finds it
    assert len(analyses) == 1


@pytest.mark.parametrize("damage", ["number", "digest", "garbage", "stem"])
def test_a_tampered_file_is_recomputed_with_a_warning(submissions, analyses, damage):
    from spbench.leaderboard.build import site_pairs

    before = _pages(site_pairs(submissions, jobs=1))
    path = pair_cache.cache_file(EDGE, CLOUD)
    assert path is not None and analyses == []
    document = json.loads(path.read_text(encoding="utf-8"))
    seed = document["content"]["seeds"]["seed0"]
    cal = next(k for k in seed if not k.startswith("_") and k != "split_hash")
    if damage == "number":  # a forged accuracy, digest left as it was
        seed[cal]["selected_accuracy"]["estimate"] = 0.99
    elif damage == "digest":  # a digest made to match content that is not the entries' (other split hashes)
        document["content"]["split_hashes"] = ["0" * 64] * 3
        document["sha256"] = pair_cache._digest(document["key"], document["content"])
    elif damage == "stem":  # a figure name that would leave the pair's folder
        document["content"]["figures"][0][0] = "../../escape"
        document["sha256"] = pair_cache._digest(document["key"], document["content"])
    text = "{not json" if damage == "garbage" else json.dumps(document)
    path.write_text(text, encoding="utf-8")
    with pytest.warns(RuntimeWarning, match="pair cache entry ignored"):
        after = _pages(site_pairs(submissions, jobs=1))
    assert analyses == [f"{EDGE}+{CLOUD}"] and after == before
    site_pairs(submissions, jobs=1)
    assert len(analyses) == 1  # the recomputed pair was written over the bad file


def test_an_oversized_file_is_not_read(submissions, analyses, monkeypatch):
    from spbench.leaderboard.build import site_pairs

    site_pairs(submissions, jobs=1)
    monkeypatch.setattr(pair_cache, "MAX_CACHE_BYTES", 1000)
    with pytest.warns(RuntimeWarning, match="larger than any pair"):
        site_pairs(submissions, jobs=1)
    assert len(analyses) == 1


def test_the_cache_off_bypasses_a_valid_file(submissions, analyses, monkeypatch):
    from spbench.leaderboard.build import site_pairs

    site_pairs(submissions, jobs=1)
    path = pair_cache.cache_file(EDGE, CLOUD)
    assert path is not None and path.is_file() and analyses == []
    stamp = path.stat().st_mtime_ns
    monkeypatch.setenv("SPBENCH_RESCORE_CACHE", "0")
    assert pair_cache.cache_dir() is None and pair_cache.cache_file(EDGE, CLOUD) is None
    site_pairs(submissions, jobs=1)
    assert len(analyses) == 1 and path.stat().st_mtime_ns == stamp


def test_a_key_names_code_predictions_splits_options_and_latency(submissions):
    from spbench.leaderboard.build import pair_code_digest

    by_name = {s.name: s for s in submissions}
    key = pair_cache.pair_key(by_name[EDGE], by_name[CLOUD], code=pair_code_digest(), sha256=lambda p: p.name)
    assert key["format"] == pair_cache.CACHE_FORMAT and key["latency_profile"] == "paper"
    assert key["code"] == pair_code_digest() and (key["edge"], key["cloud"]) == (EDGE, CLOUD)
    first = key["seeds"][0]
    assert set(first) == {
        "seed",
        "edge_predictions_sha256",
        "cloud_predictions_sha256",
        "edge_split_hash",
        "cloud_split_hash",
        "options",
    }
    assert '"bootstrap"' in first["options"][0] and '"calibrators"' in first["options"][0]
    other = pair_cache.pair_key(
        by_name[EDGE], by_name[CLOUD], code=pair_code_digest(), sha256=lambda p: p.name, latency="measured"
    )
    assert other != key
