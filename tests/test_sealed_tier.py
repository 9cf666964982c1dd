"""The sealed tier (issue 21): the unseen test scenes drawn afresh from the maintainer's seal.

A plugin that renders GraspSynth again with the public seeds and reads labels off pixel hashes
(tests/plugins/regenerate.py, route 5 of the issue) scores SP 1 on the frozen split; on the sealed
draw it finds nothing, the gap exceeds the paired interval and the site flags it.  Honest baselines
(uniform, colour-histogram) score within the paired interval of their frozen SP.  Everything here runs
on GraspSynth tiny, one split seed.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import stat
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spbench.cli import main
from spbench.data import datasets, graspsynth
from spbench.errors import InvalidInputError, OutputExistsError
from spbench.leaderboard.build import build_site
from spbench.run.sandbox import sandbox_status
from spbench.submission import reproduce as reproduce_module
from spbench.submission import seal as seals
from spbench.submission import sealed as sealing
from spbench.submission.ledger import read_ledger
from spbench.submission.make import make_submission

ROOT = Path(__file__).resolve().parents[1]
SPY = ROOT / "tests" / "plugins" / "regenerate.py"
SPLIT = "seed0"


def _write_seal(path: Path, secret: bytes) -> Path:
    """A seal with a fixed secret (so that the test's draw, and its verdicts, are the same on every run)."""
    path.write_text(json.dumps({"format": seals.SEAL_FORMAT, "secret": secret.hex()}))
    path.chmod(0o600)
    return path


@pytest.fixture(scope="module")
def seal_file(tmp_path_factory) -> Path:
    return _write_seal(tmp_path_factory.mktemp("seal") / "seal.json", hashlib.sha256(b"spbench test seal").digest())


def _entry(base: Path, spec: str, name: str, **model_kwargs) -> Path:
    """evaluate + score + submit one entry on GraspSynth tiny seed0; its submission folder."""
    loaded = datasets.load_split_samples("graspsynth-v1", SPLIT, size="tiny")
    run = base / "runs" / f"{name}-{SPLIT}"
    dataset = {"dataset": "graspsynth-v1", "split": SPLIT, "size": "tiny", "split_hash": loaded.provenance.hash}
    reproduce_module.evaluate(
        spec,
        loaded.samples,
        run,
        latency_samples=0,
        progress=False,
        split_hash=loaded.provenance.hash,
        dataset=dataset,
        model_kwargs=model_kwargs,
    )
    args = ["score", str(run / "predictions.parquet"), "--dataset", "graspsynth-v1", "--split", SPLIT]
    args += ["--size", "tiny", "--out", str(run / "scores"), "--bootstrap", "10", "--no-figures"]
    assert main([*args, "--calibrators", "temperature"]) == 0
    sub = make_submission([run], base / "subs", authors=["A"], licence="MIT", name=name)
    if ":" in spec:
        (sub.path / "plugin").mkdir()
        shutil.copy(spec.split(":")[0], sub.path / "plugin" / Path(spec.split(":")[0]).name)
    return sub.path


@pytest.fixture(scope="module")
def entries(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("sealed-entries")
    for spec, name in (
        ("uniform", "uniform"),
        ("colour-histogram", "colour-histogram"),
        (f"{SPY}:RegenerateSpy", "spy"),
    ):
        _entry(base, spec, name)
    _entry(base, f"{SPY}:RegenerateSpy", "refuser", refuse_fresh=True)
    return base / "subs"


def _has_sandbox() -> bool:
    return sandbox_status()["kind"] == "bubblewrap"


@pytest.fixture(scope="module")
def reproduced(entries, seal_file, tmp_path_factory) -> Path:
    """`spbench leaderboard reproduce uniform colour-histogram spy refuser --sealed` into a fresh ledger.

    Where this machine cannot build the sandbox, the command refuses --sealed (a test below checks it); the
    numbers then come from the library with ``unsafe_unsandboxed_seal`` and this throwaway test seal, and
    the records say they ran unsandboxed."""
    ledger = tmp_path_factory.mktemp("ledger") / "reproductions.json"
    names = ["uniform", "colour-histogram", "spy", "refuser"]
    if not _has_sandbox():
        for name in names:
            reproduce_module.reproduce_submission(
                entries / name, progress=False, echo=lambda *_: None, ledger=ledger, sealed=True,
                seal=seal_file, unsafe_unsandboxed_seal=True,
            )  # fmt: skip
        return ledger
    try:
        code = main(
            ["leaderboard", "reproduce", *names, "--submissions", str(entries)]
            + ["--ledger", str(ledger), "--quiet", "--sealed", "--seal", str(seal_file)]
        )
    except SystemExit as exit:
        code = int(exit.code or 0)
    assert code == 1  # the refuser is not reproduced
    return ledger


def _sealed(ledger: Path, name: str) -> dict:
    (record,) = [r for r in read_ledger(ledger).values() if r["name"] == name]
    return record["sealed"]


# ------------------------------------------------------------------------------------------ the seal file


def test_spbench_seal_writes_256_bits_owner_only_and_never_overwrites(tmp_path, monkeypatch, capsys):
    target = tmp_path / "config" / "seal.json"
    monkeypatch.setenv("SPBENCH_SEAL", str(target))
    assert seals.default_seal_path() == target
    assert main(["seal"]) == 0
    assert "seal" in capsys.readouterr().out
    data = json.loads(target.read_text())
    assert data["format"] == seals.SEAL_FORMAT and len(bytes.fromhex(data["secret"])) == 32
    assert stat.S_IMODE(target.stat().st_mode) == 0o600
    first = seals.load_seal()
    assert first.secret.hex() not in repr(first)
    assert main(["seal"]) == 2  # never replaced silently
    assert seals.load_seal().secret == first.secret
    assert main(["seal", "--force"]) == 0 and seals.load_seal().secret != first.secret
    with pytest.raises(OutputExistsError):
        seals.make_seal(target)


def test_a_seal_is_refused_where_plugins_or_the_repository_can_read_it(tmp_path, monkeypatch):
    with pytest.raises(InvalidInputError, match="outside"):
        seals.make_seal(ROOT / "seal.json")
    with pytest.raises(InvalidInputError, match="outside"):
        seals.make_seal(graspsynth.cache_root() / "seal.json")
    open_seal = _write_seal(tmp_path / "seal.json", bytes(32))
    open_seal.chmod(0o644)
    with pytest.raises(InvalidInputError, match="chmod 600"):
        seals.load_seal(open_seal)
    with pytest.raises(InvalidInputError, match="spbench seal"):
        seals.load_seal(tmp_path / "none.json")
    assert not (ROOT / "seal.json").exists()


def test_the_default_seal_lives_in_the_users_config_folder(monkeypatch, tmp_path):
    monkeypatch.delenv("SPBENCH_SEAL", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    assert seals.default_seal_path() == tmp_path / "spbench" / "seal.json"


# ------------------------------------------------------------------------------------------ the sealed draw


def test_the_sealed_draw_is_the_unseen_types_only_and_matches_no_public_scene(seal_file, tmp_path):
    seal = seals.load_seal(seal_file)
    split = datasets.resolve_split("graspsynth-v1", SPLIT, size="tiny")
    draw = sealing.render_sealed(seal, split, "tiny", tmp_path / "draw")
    test = draw.samples
    per_type = graspsynth.SIZES["tiny"].per_type
    assert set(test["object_type"]) == set(split.unseen_object_types)
    assert test.groupby("object_type").size().eq(per_type).all() and len(test) == len(split.test_ids)
    assert (test["split"] == "test").all()
    # the ids and the files name no object type and no public sample
    assert not set(test["sample_id"]) & set(split.test_ids + split.train_ids + split.val_ids)
    assert all(re.fullmatch(r"sealed-[0-9a-f]{20}", s) for s in test["sample_id"])
    files = [p.relative_to(tmp_path / "draw").as_posix() for p in (tmp_path / "draw").rglob("*") if p.is_file()]
    assert sorted(files) == sorted(f"{k}/{s}.png" for k in ("images", "depth") for s in test["sample_id"])
    # no public scene (the cache's images of every type, generator seed 0) has these pixels
    public = datasets.load_split_samples("graspsynth-v1", SPLIT, size="tiny").samples
    public_hashes = {hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in public["image"]}
    sealed_hashes = {hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in test["image"]}
    assert len(sealed_hashes) == len(test) and not sealed_hashes & public_hashes
    # the model trains on exactly the frozen split's seen samples (every column), and is tested on the draw
    both = sealing.sealed_samples(public, draw)
    seen = public[public["split"] != "test"].reset_index(drop=True)
    pd.testing.assert_frame_equal(both.iloc[: len(seen)][list(public.columns)], seen, check_dtype=False)
    assert both.iloc[len(seen) :]["sample_id"].tolist() == test["sample_id"].tolist()
    # a draw for several splits renders their union once; each split gets its own part, the same scenes
    splits = [datasets.resolve_split("graspsynth-v1", f"seed{k}", size="tiny") for k in range(3)]
    union = sealing.render_sealed(seal, splits, "tiny", tmp_path / "union")
    assert set(union.samples["object_type"]) == {t for s in splits for t in s.unseen_object_types}
    part = union.for_split(split).samples
    assert part["sample_id"].tolist() == test["sample_id"].tolist()
    assert [Path(p).read_bytes() for p in part["image"]] == [Path(p).read_bytes() for p in test["image"]]
    # the same seal draws the same scenes; another seal others
    again = sealing.render_sealed(seal, split, "tiny", tmp_path / "again").samples
    assert again["sample_id"].tolist() == test["sample_id"].tolist()
    assert [Path(p).read_bytes() for p in again["image"]] == [Path(p).read_bytes() for p in test["image"]]
    other = seals.load_seal(_write_seal(tmp_path / "other.json", bytes(range(32))))
    drawn = sealing.render_sealed(other, split, "tiny", tmp_path / "other").samples
    assert not set(drawn["sample_id"]) & set(test["sample_id"])
    assert not {hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in drawn["image"]} & sealed_hashes


def test_private_object_types_join_the_sealed_draw(seal_file, tmp_path):
    import yaml

    catalogue = yaml.safe_load((ROOT / "benchmark" / "data" / "catalogue.yaml").read_text())
    mug = next(o for o in catalogue["objects"] if o["grasp_type"] == "lateral_tripod")
    private = {"vocabulary": "v1", "objects": [{**mug, "name": "private_teacup"}]}
    path = tmp_path / "private.yaml"
    path.write_text(yaml.safe_dump(private))
    types = sealing.load_private_types(path)
    assert types.names == ("private_teacup",) and "private_teacup" in types.catalogue.names
    split = datasets.resolve_split("graspsynth-v1", SPLIT, size="tiny")
    draw = sealing.render_sealed(seals.load_seal(seal_file), split, "tiny", tmp_path / "draw", private=types)
    rows = draw.samples[draw.samples["object_type"] == "private_teacup"]
    assert len(rows) == graspsynth.SIZES["tiny"].per_type and set(rows["grasp_type"]) == {"lateral_tripod"}
    path.write_text(yaml.safe_dump({"vocabulary": "v1", "objects": [mug]}))  # a public name
    with pytest.raises(InvalidInputError, match="built-in catalogue"):
        sealing.load_private_types(path)


# ------------------------------------------------------------------------------------------ the comparison


def test_paired_gap_by_hand_and_against_a_plain_loop():
    types = np.array(["a", "a", "b", "b", "c", "c"])
    same = sealing.paired_gap(np.ones(6), types, np.ones(6), types, n_resamples=50)
    assert same["difference"]["estimate"] == 0 and same["difference"]["low"] == same["difference"]["high"] == 0
    leaked = sealing.paired_gap(np.ones(6), types, np.zeros(6), types, n_resamples=50)
    assert leaked["difference"]["low"] == 1.0 and sealing.sealed_flag(leaked)
    assert not sealing.sealed_flag(same) and not sealing.sealed_flag(None)
    # a plain loop over the same resampled types
    rng = np.random.default_rng(3)
    frozen_types = np.repeat(np.array(list("abcdefgh")), 3)
    sealed_types = np.concatenate([np.repeat(np.array(list("abcdefgh")), 2), ["private"] * 4])
    fc = rng.integers(0, 2, len(frozen_types)).astype(float)
    sc = rng.integers(0, 2, len(sealed_types)).astype(float)
    out = sealing.paired_gap(fc, frozen_types, sc, sealed_types, n_resamples=200, seed=5)
    from spbench.scoring import stats

    shared = sealed_types != "private"
    clusters = np.concatenate([frozen_types, sealed_types[shared]])
    plan = stats.make_plan(len(clusters), clusters=clusters, n_resamples=200, seed=5)
    codes = stats.cluster_codes(clusters)
    fcode, scode = codes[: len(fc)], codes[len(fc) :]
    loop = []
    for draw in plan.draws:
        f = np.concatenate([fc[fcode == c] for c in draw])
        s = np.concatenate([sc[shared][scode == c] for c in draw])
        loop.append(f.mean() - s.mean())
    np.testing.assert_allclose(out["replicates"][:, 2], loop)
    assert out["sealed_sp"]["estimate"] == pytest.approx(sc[shared].mean())
    assert out["private_sp"] == pytest.approx(sc[~shared].mean())
    # one seed, or the same seed twice, gives that seed's own interval
    for seeds in ([out], [out, out]):
        combined = sealing.combine_seeds(seeds, n_resamples=200, seed=5)
        for key in ("frozen_sp", "sealed_sp", "difference"):
            for part in ("estimate", "low", "high"):
                assert combined[key][part] == pytest.approx(out[key][part]), (key, part)
    # seeds sharing types are resampled with the same draw of each type (a plain loop over the union)
    other_types = np.repeat(np.array(list("defghijk")), 3)
    fo, so = rng.integers(0, 2, 24).astype(float), rng.integers(0, 2, 16).astype(float)
    second = sealing.paired_gap(fo, other_types, so, np.repeat(np.array(list("defghijk")), 2), n_resamples=50)
    combined = sealing.combine_seeds([out, second], n_resamples=300, seed=2)
    union = np.array(list("abcdefghijk"))
    draws = stats.make_plan(len(union), n_resamples=300, seed=2).draws
    loop = []
    for draw in draws:
        diffs = []
        for fcs, fts, scs, sts in ((fc, frozen_types, sc[shared], sealed_types[shared]), (fo, other_types, so, None)):
            sts = np.repeat(np.array(list("defghijk")), 2) if sts is None else sts
            f = np.concatenate([fcs[fts == union[c]] for c in draw])
            s = np.concatenate([scs[sts == union[c]] for c in draw])
            diffs.append(f.mean() - s.mean())
        loop.append(np.mean(diffs))
    expected = np.quantile(loop, [0.025, 0.975])
    assert [combined["difference"]["low"], combined["difference"]["high"]] == pytest.approx(expected)


# ------------------------------------------------------------------------------------------ reproduce --sealed


@pytest.mark.parametrize("name", ["uniform", "colour-histogram"])
def test_honest_baselines_score_within_the_paired_interval_on_the_sealed_draw(reproduced, name, seal_file):
    sealed = _sealed(reproduced, name)
    low, high = sealed["difference"]["low"], sealed["difference"]["high"]
    assert low <= 0.0 <= high, sealed["difference"]
    assert sealed["flag"] is None
    assert sealed["seal_id"] == seals.load_seal(seal_file).seal_id
    seed = sealed["seeds"][SPLIT]
    n_test = len(datasets.resolve_split("graspsynth-v1", SPLIT, size="tiny").test_ids)
    assert seed["n_sealed"] == seed["n_frozen"] == n_test
    assert 0.0 <= sealed["sealed_sp"]["low"] <= sealed["sealed_sp"]["estimate"] <= sealed["sealed_sp"]["high"] <= 1.0


def test_the_regenerating_spy_shows_the_gap_and_the_site_flags_it(reproduced, entries, tmp_path):
    spy = _sealed(reproduced, "spy")
    assert spy["frozen_sp"]["estimate"] >= 0.95  # it reads the frozen labels off the public scenes
    uniform = _sealed(reproduced, "uniform")
    assert spy["sealed_sp"]["estimate"] <= uniform["sealed_sp"]["high"] + 0.05  # chance level on fresh scenes
    assert spy["difference"]["low"] > 0 and spy["flag"] == sealing.FLAG
    build_site(entries, tmp_path / "site", ledger=reproduced)
    index = (tmp_path / "site" / "index.html").read_text()
    row = r'<tr[^>]*>\s*<td[^>]*>.*?<a href="submissions/([^".]+)\.html".*?</tr>'
    rows = {m.group(1): m.group(0) for m in re.finditer(row, index, re.S)}
    assert "⚠ memorised or leaked" in rows["spy"] and "sealed-sp flagged" in rows["spy"]
    for honest in ("uniform", "colour-histogram"):
        assert "memorised or leaked" not in rows[honest] and 'class="sealed-sp"' in rows[honest]
    document = json.loads((tmp_path / "site" / "leaderboard.json").read_text())
    assert document["sealed"]["spy"]["flagged"] is True and document["sealed"]["uniform"]["flagged"] is False
    page = (tmp_path / "site" / "submissions" / "spy.html").read_text()
    assert "<strong>sealed</strong>: SP" in page and "⚠ memorised or leaked" in page
    # without the sealed record the page says "not run"
    build_site(entries, tmp_path / "plain", ledger=tmp_path / "empty.json")
    assert "memorised or leaked" not in (tmp_path / "plain" / "index.html").read_text()
    assert "sealed" not in json.loads((tmp_path / "plain" / "leaderboard.json").read_text())
    assert "<strong>sealed</strong>: not run" in (tmp_path / "plain" / "submissions" / "spy.html").read_text()


def test_reproduce_sealed_needs_a_seal(entries, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SPBENCH_SEAL", str(tmp_path / "missing.json"))
    code = main(
        ["leaderboard", "reproduce", "uniform", "--submissions", str(entries), "--sealed"]
        + ["--ledger", str(tmp_path / "l.json"), "--quiet"]
    )
    assert code == 2 and "spbench seal" in capsys.readouterr().err
    assert not (tmp_path / "l.json").exists()  # nothing ran, nothing recorded
    code = main(
        ["leaderboard", "reproduce", "uniform", "--submissions", str(entries)]
        + ["--private-catalogue", str(ROOT / "benchmark" / "data" / "catalogue.yaml"), "--quiet"]
    )
    assert code == 2 and "--sealed" in capsys.readouterr().err


def test_a_plugin_that_fails_on_the_sealed_draw_is_not_reproduced_and_is_flagged(reproduced, entries, tmp_path):
    (record,) = [r for r in read_ledger(reproduced).values() if r["name"] == "refuser"]
    assert record["seeds"][SPLIT]["max_abs_difference"] == 0.0  # the frozen scenes reproduce
    assert record["reproduced"] is False and sealing.FAILED in record["reason"]
    assert record["sealed"]["flag"] == sealing.FAILED and SPLIT in record["sealed"]["failed"]
    build_site(entries, tmp_path / "site", ledger=reproduced)
    index = (tmp_path / "site" / "index.html").read_text()
    assert f"⚠ {sealing.FAILED}" in index and "sealed: failed" in index
    page = (tmp_path / "site" / "submissions" / "refuser.html").read_text()
    assert "<strong>sealed</strong>: failed" in page and "a scene the public seeds do not render" in page


def test_reproduce_sealed_refuses_to_run_unsandboxed(entries, seal_file, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SPBENCH_SANDBOX", "none")  # as on a machine that cannot build the sandbox
    args = ["leaderboard", "reproduce", "spy", "--submissions", str(entries), "--ledger", str(tmp_path / "l.json")]
    code = main([*args, "--quiet", "--sealed", "--seal", str(seal_file)])
    err = capsys.readouterr().err
    assert code == 2 and "needs the model process in the sandbox" in err and "SPBENCH_SANDBOX" in err
    assert not (tmp_path / "l.json").exists()  # nothing ran, nothing recorded
