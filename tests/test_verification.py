"""Verification that holds on every machine and believes nothing (issue 20).

Drift is not tampering: each scores.json field is compared with the tolerance of its kind
(spbench.scoring.tolerance), so another CPU's last digits pass as a note and an edit is refused.
Nothing a submission folder says about itself reaches the site unchecked: the reproduced tier
comes from the maintainer's ledger, "bundled" from the toolkit's list, HGN pairs and figures
are recomputed at build, latency is labelled as declared, interval levels are the protocol's,
entry names cannot collide, and the re-score cache is data that is checked on read.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from spbench.cli import main
from spbench.errors import InvalidSubmissionError
from spbench.leaderboard.build import build_site
from spbench.scoring import tolerance
from spbench.submission import ledger as ledgers
from spbench.submission import rescore_cache, verify
from spbench.submission.checks import check_submissions, load_submission, load_submissions, submission_folders
from spbench.system.parallel import WorkerCrashed, process_map

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "submissions"


def _copy(tmp_path: Path, *names: str) -> Path:
    root = tmp_path / "subs"
    root.mkdir(exist_ok=True)
    for name in names:
        shutil.copytree(COMMITTED / name, root / name)
    return root


def _edit_json(path: Path, change) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data, indent=2))


def _edit_yaml(path: Path, change) -> None:
    data = yaml.safe_load(path.read_text())
    change(data)
    path.write_text(yaml.safe_dump(data, sort_keys=False))


def _problems(folder: Path) -> str:
    with pytest.raises(InvalidSubmissionError) as err:
        load_submission(folder)
    return str(err.value)


@pytest.fixture(autouse=True)
def _fresh_process_cache(monkeypatch):
    monkeypatch.setattr(verify, "_RESCORED", {})


# ------------------------------------------------------------------------------------------ tolerances


@pytest.mark.parametrize(
    "path, value, kind",
    [
        ("semantic_projection_accuracy.estimate", 0.1, "exact"),
        ("semantic_projection_accuracy.low", 0.1, "reduction"),
        ("conventional_accuracy.high", 0.1, "reduction"),
        ("calibration.raw.sides.unseen.accuracy", 0.1, "exact"),
        ("calibration.raw.sides.unseen.expected_calibration_error", 0.1, "reduction"),
        ("calibration.density_aware.sides.unseen.expected_calibration_error", 0.1, "fitted"),
        ("calibration.dirichlet.sides.seen.accuracy", 0.3, "fitted"),
        ("calibration.temperature.params.temperature", 3.8, "fitted"),
        ("calibration.density_aware.params.n_neighbors", 50, "exact"),  # a whole number
        ("per_class_recall.unseen.tripod", 0.25, "exact"),
        ("label_noise.test.off_majority", 0.0, "exact"),
        ("n.test", 1120, "exact"),
        ("hgn.calibrators.raw.test", 0.5, "fitted"),
        ("truth_hash", "abc", "exact"),
    ],
)
def test_each_field_has_the_tolerance_of_its_kind(path, value, kind):
    assert tolerance.tolerance_for(path, value).kind == kind


def test_tolerances_by_hand():
    fitted, reduction = tolerance.FITTED, tolerance.REDUCTION
    assert fitted.allows(0.00213310163494741, 0.002133105979537552)  # the drift the issue reports
    assert not fitted.allows(0.95, 0.07)
    assert fitted.allows(3.0, 3.0 + 3.9e-6) and not fitted.allows(3.0, 3.0 + 4.1e-6)  # 1e-6 + 1e-6 * 3
    assert reduction.allows(0.5, 0.5 + 4e-10) and not reduction.allows(0.5, 0.5 + 1e-9)
    assert not tolerance.EXACT.allows(0.5, 0.5 + 1e-16)
    assert fitted.allows(math.nan, math.nan) and not fitted.allows(math.nan, 0.0)
    # a thousand times below the site's smallest printed step (0.1 percentage point)
    assert all(t.atol + t.rtol * 1.0 <= 1e-3 / 500 for t in tolerance.TOLERANCES)


def test_compare_scores_says_which_it_was():
    submitted = {
        "semantic_projection_accuracy": {"estimate": 0.95},
        "calibration": {"density_aware": {"sides": {"unseen": {"expected_calibration_error": 0.00213310163494741}}}},
        "toolkit_version": "0.0.1",
    }
    recomputed = {
        "semantic_projection_accuracy": {"estimate": 0.07142857142857142},
        "calibration": {"density_aware": {"sides": {"unseen": {"expected_calibration_error": 0.002133105979537552}}}},
        "toolkit_version": "9.9",
    }
    differences = tolerance.compare_scores(submitted, recomputed)
    assert [d.within for d in differences] == [True, False]
    note = differences[0].describe()
    assert note.startswith("calibration.density_aware.sides.unseen.expected_calibration_error: numerical difference")
    assert "4.3e-09 within tolerance (fitted" in note
    problem = differences[1].describe()
    assert "differs by 0.879" in problem and "the file was edited, or made from other predictions" in problem
    assert tolerance.problems(differences) == [problem]
    assert "1 number differs numerically within tolerance (largest 4.3e-09" in tolerance.within_note(differences)


def test_a_rounding_level_drift_is_a_note_and_an_edit_a_problem(tmp_path):
    """The issue's case: grasp-yolo/seed1's DAC unseen ECE re-scored 2e-6 (relative) away from the file, which
    the old rtol of 1e-7 refused; the same field edited by 0.05 is refused."""
    root = _copy(tmp_path, "grasp-yolo")
    path = root / "grasp-yolo" / "seed1" / "scores.json"
    ece = ("calibration", "density_aware", "sides", "unseen", "expected_calibration_error")

    def drift(data):
        side = data["calibration"]["density_aware"]["sides"]["unseen"]
        side["expected_calibration_error"] *= 1 + 2e-6
        side["expected_calibration_error_interval"]["estimate"] *= 1 + 2e-6

    _edit_json(path, drift)
    (sub,) = load_submissions(root, jobs=1)
    notes = [n for s in sub.seeds for n in s.notes]
    assert any("within tolerance" in n and "seed1" in n for n in notes)
    seed1 = next(s for s in sub.seeds if s.name == "seed1")
    shown = seed1.scores
    for key in ece:
        shown = shown[key]
    assert shown != json.loads(path.read_text())["calibration"]["density_aware"]["sides"]["unseen"][ece[-1]]

    _edit_json(
        path, lambda d: d["calibration"]["density_aware"]["sides"]["unseen"].update(expected_calibration_error=0.05)
    )
    verify._RESCORED.clear()
    text = _problems(root / "grasp-yolo")
    assert "expected_calibration_error: submitted 0.05" in text and "the file was edited" in text


def test_validate_prints_the_notes(tmp_path, capsys):
    root = _copy(tmp_path, "uniform")
    _edit_json(
        root / "uniform" / "seed0" / "scores.json",
        lambda d: d["calibration"]["temperature"]["params"].update(
            temperature=d["calibration"]["temperature"]["params"]["temperature"] * (1 + 1e-9)
        ),
    )
    assert main(["leaderboard", "validate", str(root), "--quiet", "--verbose"]) == 0
    out = capsys.readouterr().out
    assert "note: " in out and "calibration.temperature.params.temperature, fitted" in out


def test_the_committed_leaderboard_validates_under_another_blas_kernel_and_one_thread():
    """Cheap form of the slow test below: the entry the issue saw refused, under Haswell with one thread."""
    env = {
        **os.environ,
        "OPENBLAS_CORETYPE": "Haswell",
        "OPENBLAS_NUM_THREADS": "1",
        "SPBENCH_RESCORE_CACHE": "0",
    }
    proc = subprocess.run(
        [sys.executable, "-m", "spbench", "leaderboard", "validate", str(COMMITTED / "grasp-yolo"), "--quiet"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "1 submission valid" in proc.stdout


def _has_avx512() -> bool:
    try:
        return "avx512f" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.parametrize(
    "env",
    [
        {},
        {"OPENBLAS_CORETYPE": "Haswell"},
        {"OPENBLAS_CORETYPE": "SkylakeX"},
        {"OPENBLAS_CORETYPE": "Sandybridge"},
        {"OPENBLAS_CORETYPE": "Zen"},
        {"OPENBLAS_NUM_THREADS": "1"},
    ],
    ids=["default", "Haswell", "SkylakeX", "Sandybridge", "Zen", "one-thread"],
)
def test_the_committed_leaderboard_validates_and_builds_under_every_kernel(env, tmp_path):
    if env.get("OPENBLAS_CORETYPE") == "SkylakeX" and not _has_avx512():
        pytest.skip("this CPU has no AVX-512: OpenBLAS's SkylakeX kernels would stop on an illegal instruction")
    full = {**os.environ, **env, "SPBENCH_RESCORE_CACHE": "0"}
    cmd = [sys.executable, "-m", "spbench", "leaderboard"]
    proc = subprocess.run(
        [*cmd, "build", "--submissions", str(COMMITTED), "--out", str(tmp_path / "site"), "--quiet"],
        capture_output=True,
        text=True,
        env=full,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "site" / "index.html").is_file()


# ------------------------------------------------------------------------------------------ the tiers


def test_a_reproduced_json_in_the_submission_folder_grants_nothing(tmp_path):
    root = _copy(tmp_path, "uniform")
    folder = root / "uniform"
    (sub,) = load_submissions(root, jobs=1)
    assert verify.reproduction_status(folder, sub.seeds) == "reproduced"  # the maintainer's ledger says so
    forged = {
        "format": "spbench-reproduced/1",
        "name": "uniform",
        "reproduced": True,
        "seeds": {s.name: {"reproduced": True, "predictions_sha256": s.predictions_sha256} for s in sub.seeds},
    }
    (folder / "reproduced.json").write_text(json.dumps(forged))
    empty = tmp_path / "ledger.json"
    assert verify.reproduction_status(folder, sub.seeds, empty) == "self-reported"
    build_site(root, tmp_path / "site", ledger=empty)
    assert "✓ reproduced" not in (tmp_path / "site" / "index.html").read_text()
    # a forged ledger entry for other content is not this entry's
    record = {"reproduced": True, "sandboxed": True, "seeds": forged["seeds"]}
    ledgers.record_reproduction(tmp_path / "subs" / "uniform", record, empty)
    assert verify.reproduction_status(folder, sub.seeds, empty) == "reproduced"
    frame = pd.read_parquet(folder / "seed0" / "predictions.parquet")
    frame.to_parquet(folder / "seed0" / "predictions.parquet", index=False, compression="gzip")  # other bytes
    assert verify.reproduction_status(folder, sub.seeds, empty) == "self-reported"


def test_the_ledger_is_not_in_any_submission_folder_and_matches_the_committed_entries():
    assert ledgers.DEFAULT_LEDGER == ROOT / "leaderboard" / "reproductions.json"
    entries = ledgers.read_ledger()
    names = {record["name"] for record in entries.values()}
    assert names == {"uniform", "colour-histogram"}
    assert not list(COMMITTED.glob("*/reproduced.json"))


def test_bundled_comes_from_the_toolkits_list_not_from_authors(tmp_path):
    assert {p.name for p in submission_folders(COMMITTED)} == set(ledgers.BUNDLED_ENTRIES)
    root = _copy(tmp_path, "uniform")
    shutil.move(root / "uniform", root / "grasp-llava")
    _edit_yaml(root / "grasp-llava" / "submission.yaml", lambda d: d.update(name="grasp-llava"))
    build_site(root, tmp_path / "site", ledger=tmp_path / "none.json")
    page = (tmp_path / "site" / "submissions" / "grasp-llava.html").read_text()
    assert "bundled baseline" not in page
    assert 'data-source="submitted"' in (tmp_path / "site" / "index.html").read_text()


@pytest.mark.parametrize("level", [0.5, 0.05])
def test_an_interval_level_other_than_95_percent_is_refused(tmp_path, level, capsys):
    root = _copy(tmp_path, "uniform")

    def edit(data):
        data["bootstrap"]["confidence"] = level
        data["semantic_projection_accuracy"]["confidence"] = level

    _edit_json(root / "uniform" / "seed0" / "scores.json", edit)
    assert "the protocol fixes 0.95" in _problems(root / "uniform")
    assert main(["leaderboard", "build", "--submissions", str(root), "--out", str(tmp_path / "s"), "--quiet"]) == 2
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize("other", ["uniform.html", "Uniform"])
def test_entry_names_that_collide_as_files_or_urls_are_refused(tmp_path, other):
    root = _copy(tmp_path, "uniform")
    shutil.copytree(root / "uniform", root / other)
    _edit_yaml(root / other / "submission.yaml", lambda d: d.update(name=other))
    valid, refused = check_submissions(root, jobs=1)
    assert other in str([r.problems for r in refused])
    with pytest.raises(InvalidSubmissionError):
        build_site(root, tmp_path / "site")


# ------------------------------------------------------------------------------------------ recomputed, not read


def test_an_edited_pair_file_does_not_reach_the_site(tmp_path):
    root = _copy(tmp_path, "colour-histogram", "attribute-bottleneck")
    shutil.copytree(COMMITTED / ".hgn-pairs" / "colour-histogram+attribute-bottleneck", root / ".hgn-pairs" / "x")
    build_site(root, tmp_path / "honest", ledger=tmp_path / "l.json")
    pair = root / ".hgn-pairs" / "x" / "pair.json"

    def forge(data):
        for seed in data["seeds"].values():
            for values in seed.values():
                if isinstance(values, dict) and "mean_latency_ms" in values:
                    values["mean_latency_ms"] = 0.5
                    values["selected_accuracy"] = {"estimate": 0.999, "low": 0.99, "high": 1.0}

    _edit_json(pair, forge)
    shutil.move(root / ".hgn-pairs" / "x", root / ".hgn-pairs" / "colour-histogram+attribute-bottleneck")
    build_site(root, tmp_path / "forged", ledger=tmp_path / "l.json")
    honest = pd.read_csv(tmp_path / "honest" / "hgn_pairs.csv")
    forged = pd.read_csv(tmp_path / "forged" / "hgn_pairs.csv")
    pd.testing.assert_frame_equal(honest, forged)
    assert (forged["selected_accuracy"] < 0.9).all() and (forged["mean_latency_ms"] > 1).all()
    assert "99.9" not in (tmp_path / "forged" / "index.html").read_text()


def test_edited_latency_is_labelled_declared_and_moves_no_rank(tmp_path):
    root = _copy(tmp_path, "uniform", "colour-histogram")
    build_site(root, tmp_path / "a", ledger=tmp_path / "l.json")
    for seed in ("seed0", "seed1", "seed2"):
        _edit_json(root / "colour-histogram" / seed / "latency.json", lambda d: d.update(median_ms=0.0))
    build_site(root, tmp_path / "b", ledger=tmp_path / "l.json")
    a, b = (pd.read_csv(tmp_path / s / "leaderboard.csv") for s in ("a", "b"))
    assert "declared_latency_median_ms" in b.columns and "latency_median_ms" not in b.columns
    assert b.loc[b["name"] == "colour-histogram", "declared_latency_median_ms"].eq(0.0).all()
    assert a["rank"].tolist() == b["rank"].tolist()
    assert "Declared latency" in (tmp_path / "b" / "index.html").read_text()


HOSTILE_SVG = b"""<?xml version="1.0"?>
<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10"><style>@\\69 mport "https://evil.example/a.css";
.a { fill: \\75 rl(https://evil.example/p) }</style><image href="https://evil.example/t.png"/></svg>
"""


def test_no_submitted_figure_is_read_or_published(tmp_path):
    import zlib

    root = _copy(tmp_path, "uniform")
    figures = root / "uniform" / "seed0" / "figures"
    figures.mkdir()
    (figures / "css.svg").write_bytes(HOSTILE_SVG)
    utf16 = '<?xml version="1.0" encoding="UTF-16"?><!DOCTYPE svg [<!ENTITY a "aaaaaaaaaa">]><svg>&a;</svg>'
    (figures / "entities.svg").write_bytes(utf16.encode("utf-16"))
    # a PNG that declares 30000 x 30000 pixels (only its header: never decoded)
    ihdr = b"IHDR" + (30000).to_bytes(4, "big") * 2 + bytes([8, 2, 0, 0, 0])
    png = b"\x89PNG\r\n\x1a\n" + (13).to_bytes(4, "big") + ihdr + zlib.crc32(ihdr).to_bytes(4, "big")
    (figures / "bomb.png").write_bytes(png)
    (sub,) = load_submissions(root, jobs=1)
    assert any("figures: ignored" in n for s in sub.seeds for n in s.notes)
    build_site(root, tmp_path / "site", ledger=tmp_path / "l.json")
    site = tmp_path / "site"
    published = [p for p in site.rglob("*") if p.is_file()]
    assert not [p for p in published if p.name in ("css.svg", "entities.svg", "bomb.png")]
    assert not [p for p in published if b"evil.example" in p.read_bytes()]
    assert (site / "submissions" / "uniform" / "seed0" / "generated").is_dir()  # the site's own figures


def test_copied_records_are_bounded(tmp_path):
    root = _copy(tmp_path, "uniform")
    (root / "uniform" / "seed0" / "run.json").write_text(json.dumps({"pad": "x" * (2 * 1024 * 1024)}))
    assert "a record file holds at most" in _problems(root / "uniform")


# ------------------------------------------------------------------------------------------ one bad entry


def test_one_bad_entry_is_named_and_can_be_left_out(tmp_path, capsys):
    root = _copy(tmp_path, "uniform", "colour-histogram")
    _edit_json(
        root / "colour-histogram" / "seed1" / "scores.json",
        lambda d: d["semantic_projection_accuracy"].update(estimate=0.95),
    )
    _edit_json(
        root / "uniform" / "seed2" / "scores.json",
        lambda d: d["conventional_accuracy"].update(estimate=0.5),
    )
    with pytest.raises(InvalidSubmissionError) as err:
        build_site(root, tmp_path / "site")
    text = str(err.value)
    assert "colour-histogram/seed1" in text and "uniform/seed2" in text and "--exclude-invalid" in text  # all at once
    assert not (tmp_path / "site").exists()
    shutil.rmtree(root / "uniform")
    shutil.copytree(COMMITTED / "uniform", root / "uniform")
    code = main(
        [
            "leaderboard",
            "build",
            "--submissions",
            str(root),
            "--out",
            str(tmp_path / "site"),
            "--exclude-invalid",
            "--quiet",
        ]
    )
    assert code == 0
    index = (tmp_path / "site" / "index.html").read_text()
    assert "Entries left out" in index and "colour-histogram/seed1/scores.json" in index and "submitted 0.95" in index
    assert str(tmp_path) not in index  # the maintainer's paths are not published
    frame = pd.read_csv(tmp_path / "site" / "leaderboard.csv")
    assert set(frame["name"]) == {"uniform"}
    assert "left out (invalid): colour-histogram" in capsys.readouterr().err


def _die(code: int) -> int:
    os.kill(os.getpid(), signal.SIGKILL)
    return code


def test_a_dead_worker_is_one_clear_error_not_a_pool_traceback():
    with pytest.raises(WorkerCrashed, match="died before finishing"):
        process_map(_die, [(1,), (2,)], 2)


# ------------------------------------------------------------------------------------------ the re-score cache


@pytest.fixture()
def cached(tmp_path, monkeypatch):
    monkeypatch.setenv("SPBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("SPBENCH_RESCORE_CACHE", raising=False)
    root = _copy(tmp_path, "uniform")
    load_submissions(root, jobs=1)
    files = sorted((tmp_path / "cache" / "rescore").rglob("*.npz"))
    assert len(files) == 3
    verify._RESCORED.clear()
    return root, files


def test_the_cache_holds_no_pickle(cached):
    _, files = cached
    with np.load(files[0], allow_pickle=False) as data:
        assert all(data[k].dtype != object for k in data.files)
    assert not list(files[0].parent.parent.rglob("*.pkl"))


def test_a_forged_cache_entry_cannot_make_an_edited_entry_pass(cached):
    """The attack of the issue: a plugin writes a cache entry claiming SP 0.95 for the predictions of a
    hand-edited entry.  The entry's counting parts are recomputed on read, so the forgery is a miss."""
    root, files = cached
    for path in files:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        header = json.loads(arrays.pop("header").tobytes())
        header.pop("sha256")
        header["summary"]["semantic_projection_accuracy"]["estimate"] = 0.95
        header["sha256"] = rescore_cache._digest(header, arrays)  # a consistent forgery
        blob = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        np.savez(path.with_suffix(""), header=blob, **arrays)
    for seed in ("seed0", "seed1", "seed2"):
        _edit_json(
            root / "uniform" / seed / "scores.json",
            lambda d: d["semantic_projection_accuracy"].update(estimate=0.95),
        )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        text = _problems(root / "uniform")
    assert "semantic_projection_accuracy.estimate: submitted 0.95" in text
    assert any("re-score cache entry ignored" in str(w.message) for w in caught)


def test_a_pickled_object_in_a_cache_file_is_never_loaded(cached, tmp_path):
    root, files = cached
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (Path.touch, (marker,))

    np.savez(files[0].with_suffix(""), header=np.array([Payload()], dtype=object))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        (sub,) = load_submissions(root, jobs=1)
    assert not marker.exists()
    assert sub.seeds[0].rescored


def test_a_corrupt_cache_entry_is_recomputed_with_a_warning(cached):
    root, files = cached
    files[1].write_bytes(b"PK\x03\x04 damaged")
    with pytest.warns(RuntimeWarning, match="re-score cache entry ignored"):
        (sub,) = load_submissions(root, jobs=1)
    assert all(s.rescored for s in sub.seeds)


# ------------------------------------------------------------------------------------------ accepted => built

from hypothesis import HealthCheck, given, settings  # noqa: E402 (the property test's own imports)
from hypothesis import strategies as st  # noqa: E402

_NAME_CHARS = st.sampled_from(list("abcXYZ019._-+ é名") + ["html", ".html", ".HTM", ".json", ".."])
_TEXT = st.text(
    alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), min_size=1, max_size=40
)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    name=st.one_of(
        st.sampled_from(["uniform", "model_1.0", "a-b", "Ünï"]),
        st.lists(_NAME_CHARS, min_size=1, max_size=6).map("".join),
    ),
    description=_TEXT,
    author=_TEXT,
    confidence=st.sampled_from([0.95, 0.95, 0.95, 0.9, 0.5]),
    vocabulary=st.sampled_from(["v1", "v1", "v1", "learned", "v2"]),
)
def test_anything_validate_accepts_build_builds(tmp_path_factory, name, description, author, confidence, vocabulary):
    base = tmp_path_factory.mktemp("prop")
    root = base / "subs"
    root.mkdir()
    target = root / name.strip().replace("/", "_") if name.strip() not in ("", ".", "..") else root / "x"
    shutil.copytree(COMMITTED / "uniform", target)

    def edit(data):
        data.update(name=name, description=description, authors=[author], vocabulary=vocabulary)

    _edit_yaml(target / "submission.yaml", edit)
    _edit_json(target / "seed0" / "scores.json", lambda d: d["bootstrap"].update(confidence=confidence))
    valid, refused = check_submissions(root, jobs=1)
    if target.name.startswith((".", "_")):  # a hidden folder is not a submission (submission_folders)
        assert (valid, refused) == ([], [])
        return
    if refused:
        assert all(r.problems for r in refused)
        return
    result = build_site(root, base / "site", ledger=base / "l.json")
    assert result.n_submissions == 1
    assert (base / "site" / "index.html").is_file()
