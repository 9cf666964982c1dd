"""Build the static leaderboard site from a folder of submissions.

``build_site("submissions", "site")`` validates every submission
(:mod:`spbench.submission.checks`), computes the tables (:mod:`spbench.leaderboard.tables`)
and writes::

    site/index.html                      every main table, then the per-seed tables
    site/submissions/<name>.html         one page per submission (metadata, per-seed scores, figures)
    site/submissions/<name>/seedN/...    the submission's figures and run records
    site/leaderboard.csv                 one row per (table, entry)
    site/leaderboard.json                tables, entries and every submission's metadata
    site/static/style.css
    site/.spbench-site                   marks the folder as a site this builder may replace

The site is built in a temporary sibling folder and renamed onto ``out``
only when complete, so a failed build leaves an earlier site untouched.
Every metadata string is HTML-escaped (Jinja2 autoescape); pages carry a
Content-Security-Policy that allows only their own inline script (by hash),
their stylesheet and their images: no external resources at all.
"""

from __future__ import annotations

import base64
import functools
import hashlib
import json
import math
import re
import shutil
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast
from urllib.parse import quote

import pandas as pd
from jinja2 import Environment, FileSystemLoader, StrictUndefined

from spbench.baselines import REGISTRY
from spbench.errors import InvalidInputError, InvalidSubmissionError, OutputExistsError
from spbench.hgn.figures import FIGURE_TEXT
from spbench.io import file_sha256, swap_directory, write_json_atomic, write_table_atomic, write_text_atomic
from spbench.leaderboard import pair_cache, plots
from spbench.leaderboard.pair_cache import Figures
from spbench.leaderboard.pairs import Pair, analyse_pair, candidate_pairs, declared_pairs, pair_ends, pair_rows
from spbench.leaderboard.ranking import RANKING_RULE
from spbench.leaderboard.tables import (
    Entry,
    Table,
    build_tables,
    leaderboard_document,
    pretraining_kind,
    seed_table,
    table_records,
)
from spbench.leaderboard.values import Value, mean_values, pick_lowest
from spbench.scoring.score import ScoreResult
from spbench.submission import checks as submission_checks
from spbench.submission import ledger as ledgers
from spbench.submission.checks import SCORES_FILE, SeedScores, Submission, default_jobs
from spbench.submission.meta import SubmissionMeta
from spbench.submission.sealed import sealed_verdict
from spbench.submission.verify import code_digest, csv_safe_frame, reproduction_status, rescored_for
from spbench.system.parallel import process_map
from spbench.version import __version__
from spbench.vocabulary import load_vocabulary
from spbench.wording import audience, option

HERE = Path(__file__).resolve().parent
TEMPLATES = HERE / "templates"
STATIC = HERE / "static"
SITE_MARKER = ".spbench-site"
SITE_FORMAT = "spbench-site/1"


@dataclass(frozen=True)
class BuildResult:
    """Where the site went and what it holds."""

    out: Path
    n_submissions: int
    n_tables: int
    n_pairs: int = 0
    #: entries left out (``exclude_invalid``), by folder name
    refused: tuple[str, ...] = ()


# ------------------------------------------------------------------ formatting (template filters)


def _finite(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def pct(x: Any, digits: int = 1) -> str:
    """A fraction shown in percent (``0.3625`` → ``"36.2"``); ``"n/a"`` when undefined."""
    return f"{100 * x:.{digits}f}" if _finite(x) else "n/a"


def num(x: Any, digits: int = 3) -> str:
    return f"{x:.{digits}f}" if _finite(x) else "n/a"


def pp(x: Any, digits: int = 1) -> str:
    """A difference of fractions in signed percentage points (``-0.031`` → ``"−3.1"``)."""
    return f"{100 * x:+.{digits}f}".replace("-", "−") if _finite(x) else "n/a"


def sort_value(x: Any) -> str:
    """The ``data-value`` of a sortable cell: the number, or empty when undefined (sorts last)."""
    return repr(float(x)) if _finite(x) else ""


def params(n: Any) -> str:
    """``1234567`` → ``"1.23 M"``."""
    if not _finite(n):
        return "n/a"
    for size, unit in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return str(int(n))


def interval(value: Value | None, digits: int = 1) -> str:
    """``"[33.4, 39.0]"`` in percent, or ``""`` without an interval."""
    if value is None or not value.has_interval:
        return ""
    return f"[{pct(value.low, digits)}, {pct(value.high, digits)}]"


def std(value: Value | None, digits: int = 1) -> str:
    """``"± 1.2"`` in percentage points, or ``""`` when there is no spread (one seed)."""
    if value is None or not _finite(value.std):
        return ""
    return f"± {100 * value.std:.{digits}f}"


@functools.lru_cache(maxsize=1)
def _environment() -> Environment:
    """The Jinja environment, made once per process: it caches compiled templates (compiling them again for
    every page was most of a 100-entry build)."""
    env = Environment(
        loader=FileSystemLoader(str(TEMPLATES)),
        autoescape=True,
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )

    env.filters.update(pretraining_kind=pretraining_kind)
    env.filters.update(
        pct=pct,
        pp=pp,
        num=num,
        sort_value=sort_value,
        params=params,
        interval=interval,
        std=std,
        urlpart=lambda s: quote(str(s), safe=""),
    )
    env.globals["site_format"] = SITE_FORMAT
    env.globals["repository"] = _repository_links()
    return env


def data_date(submissions: Sequence[Submission]) -> str | None:
    """The site's date: the newest ``date`` of its submissions (YYYY-MM-DD), None without any.  Never
    today's date, so the same submissions give the same bytes."""
    dates = [s.meta.date for s in submissions]
    return max(dates).isoformat() if dates else None


#: Repository files the header links to, copied into the site (site path -> path in the repository).
REPOSITORY_FILES = {
    "docs/protocol.md": "docs/protocol.md",
    "docs/leaderboard.md": "docs/leaderboard.md",
    "docs/submitting.md": "submissions/README.md",
    "docs/CITATION.cff": "CITATION.cff",
}


def _repository_root() -> Path:
    return HERE.parent


@functools.lru_cache(maxsize=1)
def _repository_links() -> dict[str, bool]:
    """Site path -> True for each of :data:`REPOSITORY_FILES` that this checkout has (an installed toolkit
    without its repository has none: the header then names them as text)."""
    root = _repository_root()
    return {site: (root / repo).is_file() for site, repo in REPOSITORY_FILES.items()}


def _script() -> tuple[str, str]:
    """The inline sorting script and its CSP hash source."""
    text = (STATIC / "sort.js").read_text(encoding="utf-8")
    digest = base64.b64encode(hashlib.sha256(text.encode("utf-8")).digest()).decode("ascii")
    return text, f"sha256-{digest}"


# ------------------------------------------------------------------ rendering (pure: strings out)


#: The largest predictions.parquet the site copies for download (bytes); a larger one gets a note instead.
MAX_PREDICTIONS_COPY = 16 * 1024 * 1024


def _facets(submissions: Sequence[Submission]) -> dict[str, dict[str, str]]:
    """entry name -> what the index's filters and search read (the data-* attributes of its rows)."""
    out = {}
    for sub in submissions:
        model = sub.meta.model
        out[sub.name] = {
            "role": " ".join(model.roles),
            "focus": "yes" if model.uses_focus_point else "no",
            "depth": "yes" if model.uses_depth else "no",
            "pretraining": pretraining_kind(model.pretraining),
            "source": "bundled" if sub.name in ledgers.BUNDLED_ENTRIES else "submitted",
            "search": " ".join(x for x in (sub.name, model.backbone or "") if x).lower(),
        }
    return out


def _joined(*values: str) -> str:
    return " ".join(sorted({w for v in values for w in v.split()}))


def hgn_groups(
    rows: Sequence[dict[str, Any]],
    ends: dict[str, Any] | None = None,
    facets: dict[str, dict[str, str]] | None = None,
) -> list[dict[str, Any]]:
    """The index's HGN table: one group per pair, {"lead": its chosen row (see
    :func:`spbench.leaderboard.pairs.pair_rows`), "others": the other calibrators' rows, "refs": its edge-only and
    cloud-only reference points, "facets": the filter attributes (each the union of the two entries')}.
    Real trade-offs first, by selected accuracy (best first); degenerate pairs after them."""
    by_pair: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        by_pair.setdefault(row["pair"], []).append(row)
    facets = facets or {}
    groups: list[dict[str, Any]] = []
    for name, items in by_pair.items():
        lead = next((r for r in items if r.get("chosen")), items[0])
        refs = []
        for kind, entry in (("edge_only", lead["edge"]), ("cloud_only", lead["cloud"])):
            point = (ends or {}).get(name, {}).get(kind)
            if not point:
                continue
            ms, acc = point
            refs.append(
                {
                    "kind": kind.replace("_", "-"),
                    "entry": entry,
                    "mean_latency_ms": ms,
                    "accuracy": acc,
                    "offload_rate": 0.0 if kind == "edge_only" else 1.0,
                    "best_within_50ms": acc if ms <= 50 else float("nan"),
                    "best_within_150ms": acc if ms <= 150 else float("nan"),
                }
            )
        a, b = facets.get(lead["edge"], {}), facets.get(lead["cloud"], {})
        keys = ("role", "focus", "depth", "pretraining", "source", "search")
        groups.append(
            {
                "name": name,
                "lead": lead,
                "others": [r for r in items if r is not lead],
                "refs": refs,
                "facets": {
                    k: (a.get(k, "") + " " + b.get(k, "")).strip()
                    if k == "search"
                    else _joined(a.get(k, ""), b.get(k, ""))
                    for k in keys
                },
            }
        )
    acc = lambda g: g["lead"]["selected_accuracy"]["estimate"]  # noqa: E731
    groups.sort(key=lambda g: (bool(g["lead"].get("degenerate")), -(acc(g) if _finite(acc(g)) else -1.0)))
    return groups


def rank_notes(table: Table) -> dict[str, Any]:
    """What the index says about a table's ties: {"tied": entry name -> the names sharing its rank,
    "inversion": (higher-ranked name, its SP, lower-ranked name, its SP) where an entry with the lower
    SP estimate ranks above one with a higher estimate (paired ties), else None}."""
    by_rank: dict[int, list[str]] = {}
    for e in table.entries:
        if e.rank is not None:
            by_rank.setdefault(e.rank, []).append(e.name)
    tied = {n: [m for m in names if m != n] for names in by_rank.values() if len(names) > 1 for n in names}
    inversion = None

    def sp(e: Entry) -> float | None:
        v = e.values.get("semantic_projection_accuracy")
        return v.estimate if v is not None and _finite(v.estimate) else None

    ranked = [e for e in table.entries if e.rank is not None and sp(e) is not None]
    for a in ranked:
        for b in ranked:
            ra, rb, sa, sb = a.rank, b.rank, sp(a), sp(b)
            assert ra is not None and rb is not None and sa is not None and sb is not None  # ranked's filter
            if ra < rb and sa < sb:
                inversion = (a.name, sp(a), b.name, sp(b))
                break
        if inversion:
            break
    return {"tied": tied, "inversion": inversion}


def _pair_frame(pairs: Iterable[dict[str, Any]]) -> pd.DataFrame:
    """hgn_pairs.csv: one row per (pair, calibrator), intervals as _low/_high columns, fractions."""
    records = []
    for row in pairs:
        flat = {k: v for k, v in row.items() if not isinstance(v, (dict, tuple))}
        flat["split_hashes"] = " ".join(row["split_hashes"])
        for key in ("selected_accuracy", "oracle_accuracy", "uui_selected", "mix_accuracy"):
            for part, suffix in (("estimate", ""), ("low", "_low"), ("high", "_high")):
                flat[f"{key}{suffix}"] = row[key][part]
        records.append(flat)
    return pd.DataFrame.from_records(records) if records else pd.DataFrame(columns=["pair", "calibrator"])


def render_index(
    tables: Sequence[Table],
    submissions: Sequence[Submission],
    *,
    toolkit_version: str,
    pairs: Iterable[dict[str, Any]] = (),
    figures: dict[str, str] | None = None,
    refused: Iterable[dict[str, Any]] = (),
    ends: dict[str, Any] | None = None,
    repository_url: str | None = None,
    sealed: Mapping[str, dict[str, Any] | None] | None = None,
) -> str:
    """The HTML of index.html: ``pairs`` the rows of :func:`spbench.leaderboard.pairs.pair_rows`, ``ends`` their
    :func:`spbench.leaderboard.pairs.pair_ends` (the edge-only / cloud-only reference rows); ``repository_url``
    (:func:`check_repository_url`) adds a "repository" link to the header; ``sealed`` entry name ->
    :func:`sealed_view` (the sealed SP beside the frozen SP, and the flag)."""
    script, script_hash = _script()
    main = [t for t in tables if t.kind == "main"]
    per_seed = [t for t in tables if t.kind == "seed"]
    pairs = list(pairs)
    return (
        _environment()
        .get_template("index.html.j2")
        .render(
            main_tables=main,
            seed_tables=per_seed,
            n_submissions=len(submissions),
            ranking_rule=RANKING_RULE,
            rank_notes={t.id: rank_notes(t) for t in tables},
            data_date=data_date(submissions),
            pairs=pairs,
            hgn=hgn_groups(pairs, ends, _facets(submissions)),
            figures=figures or {},
            refused=list(refused),
            toolkit_version=toolkit_version,
            script=script,
            script_hash=script_hash,
            root="",
            repository_url=repository_url,
            sealed=sealed or {},
        )
    )


def sealed_view(submission: Submission, ledger: dict[str, Any] | None) -> dict[str, Any] | None:
    """What the site shows of an entry's sealed tier: the ledger's sealed record for its current content
    (:func:`spbench.submission.ledger.sealed_result`) with its ``verdict`` recomputed from its paired interval
    (:func:`spbench.submission.sealed.sealed_verdict`: memorised or leaked, failed on the sealed draw, or None)
    and ``flagged`` (a verdict); None without one."""
    result = ledgers.sealed_result(submission.path, submission.seeds, {} if ledger is None else ledger)
    if result is None:
        return None
    verdict = sealed_verdict(result)
    return {
        **result,
        "verdict": verdict,
        "flagged": verdict is not None,
        "failed": dict(result.get("failed") or {}),
        "seeds": dict(result.get("seeds") or {}),
    }


def check_repository_url(url: str | None) -> str | None:
    """``url`` without a trailing ``/`` if it is an http(s) link (the source repository the header links to),
    None for None; anything else is an InvalidInputError naming the option."""
    if url is None:
        return None
    if not isinstance(url, str) or not re.fullmatch(r"https?://[^\s/?#]+(/[^\s?#]*)?", url.strip()):
        name = "--repository-url" if audience() == "cli" else "repository_url"
        raise InvalidInputError(
            f"{name} {url!r}: not an http:// or https:// link to a repository (e.g. https://github.com/OWNER/spbench)"
        )
    return url.strip().rstrip("/")


def repository_path(module: str) -> str:
    """The repository file of a module of the package (``spbench.baselines.uniform`` → ``baselines/uniform.py``;
    ``spbench.x`` → ``benchmark/x.py``): the folders map onto ``spbench`` as ``pyproject.toml`` says."""
    parts = module.split(".")
    folder = {"baselines": "baselines", "leaderboard": "leaderboard"}.get(parts[1] if len(parts) > 1 else "", "")
    rest = parts[2:] if folder else parts[1:]
    return "/".join([folder or "benchmark", *rest]) + ".py"


def bundled_source(meta: SubmissionMeta, repository_url: str | None = None) -> dict[str, str | None] | None:
    """Where a bundled baseline's code lives ({"module": "baselines/uniform.py", "href": None}), or None for
    other entries; ``href`` is ``repository_url/blob/HEAD/<module>`` when a repository URL is given.  Bundled
    is the toolkit's own list (:data:`spbench.submission.ledger.BUNDLED_ENTRIES`), never what ``authors`` says."""
    target = REGISTRY.get(meta.name)
    if target is None or meta.name not in ledgers.BUNDLED_ENTRIES:
        return None
    module = repository_path(target.split(":", 1)[0])
    return {"module": module, "href": f"{repository_url}/blob/HEAD/{module}" if repository_url else None}


def render_submission(
    submission: Submission,
    tables: Sequence[Table],
    *,
    toolkit_version: str,
    generated: dict[str, list[tuple[str, str, str]]] | None = None,
    ledger: dict[str, Any] | None = None,
    downloads: dict[str, dict[str, Any]] | None = None,
    pair_pages: Iterable[str] = (),
    site_date: str | None = None,
    repository_url: str | None = None,
) -> str:
    """The HTML of one submission's page: ``downloads`` seed name -> :func:`copy_predictions`'s record,
    ``pair_pages`` the names of the HGN pairs this entry is in that have a page, ``site_date`` the site's
    :func:`data_date` (default: this submission's date), ``repository_url`` the source repository (a header
    link, and a bundled baseline's source links to its module there)."""
    rows = seed_table(submission)
    mean = mean_values([r["values"] for r in rows])
    calibrators = sorted({k.split(":", 1)[1] for r in rows for k in r["values"] if k.startswith("calibrator:")})
    placements = [(t, e) for t in tables for e in t.entries if e.name == submission.name]
    records = {s.name: list(s.files) for s in submission.seeds}
    script, script_hash = _script()

    status = reproduction_status(submission.path, submission.seeds, {} if ledger is None else ledger)
    record = ledgers.record_for(submission.path, list(submission.seeds), {} if ledger is None else ledger)
    if status == "reproduced":
        reproduction = (
            "yes, by the maintainer (the plugin was run again on the frozen splits and gave these predictions)"
        )
    elif record is not None and record.get("sandboxed") is False:
        reproduction = "no: self-reported (the maintainer's run again was not sandboxed, so it grants no tier)"
    else:
        reproduction = "no: self-reported (the plugin was not run again)"
    return (
        _environment()
        .get_template("submission.html.j2")
        .render(
            bundled_source=bundled_source(submission.meta, repository_url),
            repository_url=repository_url,
            reproduction=reproduction,
            sealed=sealed_view(submission, ledger),
            downloads=downloads or {},
            pair_pages=list(pair_pages),
            commands={s.name: _run_command(s) for s in submission.seeds},
            data_date=site_date or submission.meta.date.isoformat(),
            generated=generated or {},
            sub=submission,
            meta=submission.meta,
            rows=rows,
            mean=mean,
            calibrators=calibrators,
            placements=placements,
            records=records,
            toolkit_version=toolkit_version,
            script=script,
            script_hash=script_hash,
            root="../",
        )
    )


def _run_command(seed: SeedScores) -> str | None:
    """The command a seed's run.json records having run it (its ``command`` field), if it has one."""
    command = (seed.records.get("run.json") or {}).get("command")
    if isinstance(command, list) and all(isinstance(c, str) for c in command):
        command = " ".join(command)
    return command if isinstance(command, str) and command.strip() else None


# ------------------------------------------------------------------ the I/O shell


def copy_predictions(site: Path, submission: Submission) -> dict[str, dict[str, Any]]:
    """Copy each seed's predictions.parquet into the site for download, where it is a regular file (no
    symlink) of at most :data:`MAX_PREDICTIONS_COPY` bytes whose SHA-256 is the one validation checked.
    seed name -> {"href": path relative to the site's submissions/ folder, "bytes": n} or {"note": why not}."""
    from spbench.tables.predictions import PREDICTIONS_FILE

    out: dict[str, dict[str, Any]] = {}
    for seed in submission.seeds:
        source = Path(submission.path) / seed.name / PREDICTIONS_FILE
        if not seed.predictions_included or not seed.predictions_sha256:
            continue
        if source.is_symlink() or not source.is_file():
            out[seed.name] = {"note": "not copied: not a regular file"}
            continue
        size = source.stat().st_size
        if size > MAX_PREDICTIONS_COPY:
            bound = MAX_PREDICTIONS_COPY // 2**20
            out[seed.name] = {"note": f"not copied: {size / 2**20:.1f} MiB, over the site's {bound} MiB bound"}
            continue
        digest = hashlib.sha256()
        with source.open("rb") as handle:
            for chunk in iter(lambda: handle.read(1 << 20), b""):
                digest.update(chunk)
        if digest.hexdigest() != seed.predictions_sha256:
            out[seed.name] = {"note": "not copied: the file changed since validation"}
            continue
        target = site / "submissions" / submission.name / seed.name / PREDICTIONS_FILE
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, target)
        out[seed.name] = {"href": f"{submission.name}/{seed.name}/{PREDICTIONS_FILE}", "bytes": size}
    return out


def write_repository_files(site: Path) -> None:
    """The repository documents the header links to (:data:`REPOSITORY_FILES`), copied as they are."""
    root = _repository_root()
    for site_path, repo_path in REPOSITORY_FILES.items():
        if (root / repo_path).is_file():
            write_text_atomic(site / site_path, (root / repo_path).read_text(encoding="utf-8"))


def _check_out(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"{out}: exists and is not a directory; choose another {option('out')}")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise OutputExistsError(
                f"{out}: exists and is not empty; pass {option('force')} to replace an earlier site, or choose "
                f"another {option('out')}"
            )
        if not (out / SITE_MARKER).is_file():
            raise OutputExistsError(
                f"{out}: not empty and not a leaderboard site (no {SITE_MARKER}); refusing "
                f"to replace it even with {option('force')}. Choose another {option('out')}"
            )


def _majority_rate(table: Table, submissions: Sequence[Submission]) -> float | None:
    """Mean over the table's seeds of the train-majority class's accuracy on unseen types, if recorded."""
    values = []
    for sub in submissions:
        for seed in sub.seeds:
            if seed.split_hash in table.split_hashes:
                rate = ((seed.scores.get("chance_lines") or {}).get("majority_class") or {}).get("accuracy") or {}
                if isinstance(rate.get("unseen"), (int, float)):
                    values.append(float(rate["unseen"]))
        if values:
            break
    return sum(values) / len(values) if values else None


def write_figures(
    site: Path,
    submissions: Sequence[Submission],
    tables: Sequence[Table],
    pairs: Sequence[dict[str, Any]],
    ends: dict[str, Any],
) -> dict[str, str]:
    """The overview SVGs: table id -> file name of its SP-vs-conventional plot, "hgn" -> the HGN plane."""
    names = {}
    for table in tables:
        if table.kind != "main" or not table.entries:
            continue
        name = f"figures/{table.id}-sp-vs-conventional.svg"
        write_text_atomic(site / name, plots.sp_vs_conventional(table, majority=_majority_rate(table, submissions)))
        names[table.id] = name
    if pairs:
        write_text_atomic(site / "figures" / "hgn-accuracy-latency.svg", plots.accuracy_latency(list(pairs), ends))
        names["hgn"] = "figures/hgn-accuracy-latency.svg"
    return names


def write_model_figures(site: Path, submission: Submission) -> dict[str, list[tuple[str, str, str]]]:
    """Per re-scored seed: reliability diagrams (seen, unseen; raw and the best calibrator) and the unseen
    confusion matrix, drawn from the re-scored result. seed name -> [(file, caption, alt)]."""
    out: dict[str, list[tuple[str, str, str]]] = {}
    for seed in submission.seeds:
        # a re-scored seed has its predictions' hash (validation hashed them to re-score)
        result = rescored_for(cast(str, seed.predictions_sha256), seed.scores) if seed.rescored else None
        if result is None:
            continue
        vocab = load_vocabulary(seed.scores["vocabulary"]["name"])
        calibration = result.summary["calibration"]
        best = pick_lowest(
            {
                c: calibration[c]["sides"]["unseen"]["expected_calibration_error"]
                for c in calibration
                if c != "raw" and calibration[c].get("available")
            }
        )
        shown = ["raw"] + ([best] if best else [])
        items = []
        sides = (("test", "unseen", "unseen types (test)"), ("val", "seen", "seen types (validation)"))
        for split, side, words in sides:
            tables = {
                c: (result.reliability[(c, split)], calibration[c]["sides"][side]["expected_calibration_error"])
                for c in shown
                if (c, split) in result.reliability
            }
            if not tables:
                continue
            name = f"{seed.name}/generated/reliability_{side}.svg"
            write_text_atomic(site / "submissions" / submission.name / name, plots.reliability_svg(tables, side=side))
            items.append(
                (
                    name,
                    f"Reliability on {words}: {' and '.join(shown)} (ECE in each title)",
                    f"Reliability diagrams of {submission.name} on {words}: accuracy per confidence bin "
                    f"against the diagonal, for {', '.join(shown)}",
                )
            )
        if "test" in result.confusion:
            name = f"{seed.name}/generated/confusion_unseen.svg"
            acc = result.summary["semantic_projection_accuracy"]["estimate"]
            svg = plots.confusion_svg(
                result.confusion["test"], vocab.ids, title=f"Unseen types (test), accuracy {100 * acc:.1f} %"
            )
            write_text_atomic(site / "submissions" / submission.name / name, svg)
            items.append(
                (
                    name,
                    "Confusion matrix on unseen types (rows: true grasp type, row-normalised, counts)",
                    f"Confusion matrix of {submission.name} on unseen object types",
                )
            )
        out[seed.name] = items
    return out


def pair_seed_rows(pair: Pair) -> list[dict[str, Any]]:
    """One row per (seed, calibrator) of a loaded pair, in the shape of :func:`spbench.leaderboard.pairs.pair_rows`."""
    rows = []
    for seed_name in sorted(pair.seeds, key=lambda n: (len(n), n)):
        values = pair.seeds[seed_name]
        for cal in [c for c in values if not c.startswith("_") and c != "split_hash"]:
            rows.append({"seed": seed_name, "calibrator": cal, **values[cal]})
    return rows


def pair_page_task(
    edge: Submission,
    cloud: Submission,
    scored: Mapping[str, ScoreResult | None] | None = None,
    declared: Mapping[str, Any] | None = None,
) -> tuple[Pair, Figures]:
    """One HGN pair recomputed for the site, on a worker process of :func:`site_pairs`: every seed's
    numbers from the two entries' published predictions and the frozen splits
    (:func:`spbench.leaderboard.pairs.analyse_pair`; nothing is read from a pair.json), and the pair page's
    figures (the paper's Figs. 17-22 on the first seed) as (stem, SVG text)."""
    pair, drawn = analyse_pair(edge, cloud, scored=scored, declared=declared)
    assert drawn is not None, f"{edge.name}+{cloud.name}: no seed to draw the pair's figures from"
    res, cals = drawn
    return pair, plots.pair_svgs(res, cals)


@functools.cache
def pair_code_digest() -> str:
    """What a cached pair was computed with: :func:`spbench.submission.verify.code_digest` (the ``spbench``
    package, Python and the numeric libraries) and every ``.py`` file of this package (the figures)."""
    h = hashlib.sha256(code_digest().encode() + b"\0")
    root = Path(__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def site_pairs(
    submissions: Sequence[Submission], *, jobs: int = 1, progress: Callable[[int, int], None] | None = None
) -> list[tuple[Pair, Figures]]:
    """(Pair, figures) of every HGN pair of ``submissions`` (:func:`spbench.leaderboard.pairs.candidate_pairs`):
    from the pair cache (:mod:`spbench.leaderboard.pair_cache`) where it holds the pair for the same predictions,
    splits, options and code, else recomputed on up to ``jobs`` processes, each seed starting from the
    result validation re-scored, and written to the cache.  A cold and a warm build give the same pairs."""
    declared = declared_pairs(submissions)
    hashes: dict[Path, str] = {}

    def sha256(path: Path) -> str:  # each predictions file hashed once, as it is now
        if path not in hashes:
            hashes[path] = file_sha256(path)
        return hashes[path]

    caching = pair_cache.cache_dir() is not None
    found: list[tuple[dict[str, Any] | None, Submission, dict[str, Any] | None]] = []
    tasks, todo = [], []
    for edge, cloud in candidate_pairs(submissions):
        record = declared.get(f"{edge.name}+{cloud.name}")
        key = pair_cache.pair_key(edge, cloud, code=pair_code_digest(), sha256=sha256) if caching else None
        path = pair_cache.cache_file(edge.name, cloud.name) if caching else None
        data = pair_cache.read(path, key) if key is not None else None
        found.append((data, edge, record))
        if data is None:
            scored = {s.name: rescored_for(s.predictions_sha256 or "", s.scores) for s in edge.seeds if s.rescored}
            tasks.append((edge, cloud, scored, record))
            todo.append((len(found) - 1, key, path))
    computed = process_map(pair_page_task, tasks, jobs, progress=progress) if tasks else []
    for (at, key, path), (pair, figures) in zip(todo, computed, strict=True):
        data = pair_cache.content(pair, figures)
        if key is not None:
            pair_cache.write(path, key, data)
        found[at] = (data, *found[at][1:])
    # every None of found was computed above
    return [pair_cache.pair_of(cast(dict[str, Any], data), edge, record) for data, edge, record in found]


def write_pair_pages(
    site: Path,
    drawn: Iterable[tuple[Pair, Figures]],
    *,
    toolkit_version: str,
    site_date: str | None = None,
    repository_url: str | None = None,
) -> list[str]:
    """pairs/<edge>+<cloud>.html per recomputed pair of :func:`site_pairs`, with its figures as SVG;
    ``site_date``: the footer's date (:func:`data_date`); ``repository_url``: the header's repository link."""
    script, script_hash = _script()
    written = []
    for pair, svgs in drawn:
        folder = site / "pairs" / pair.name
        items = []
        for stem, svg in svgs:
            caption, alt = FIGURE_TEXT.get(stem.split("_", 1)[0], (stem, stem))
            if stem.endswith("_mix") and stem.startswith("fig18"):
                caption, alt = (caption.replace("as θ moves", "as θ moves, on the 80/20 mix"), alt + " (80/20 mix)")
            write_text_atomic(folder / f"{stem}.svg", svg)
            items.append(
                {
                    "href": f"{quote(pair.name, safe='')}/{stem}.svg",
                    "caption": caption,
                    "alt": alt,
                    "wide": stem.startswith(("fig17", "fig19", "fig21")),
                }
            )  # multi-panel: full width
        seeds = pair_seed_rows(pair)
        html = (
            _environment()
            .get_template("pair.html.j2")
            .render(
                pair=pair,
                latency=pair.latency,
                seeds=seeds,
                figures=items,
                figure_seed=min(pair.seeds, key=lambda n: (len(n), n)) if pair.seeds else "",
                data_date=site_date,
                toolkit_version=toolkit_version,
                script=script,
                script_hash=script_hash,
                root="../",
                repository_url=repository_url,
            )
        )
        write_text_atomic(site / "pairs" / f"{pair.name}.html", html)
        written.append(f"pairs/{pair.name}.html")
    return written


def write_site(
    site: Path,
    submissions: Sequence[Submission],
    tables: Sequence[Table],
    *,
    toolkit_version: str,
    pairs: Sequence[dict[str, Any]] = (),
    ends: dict[str, Any] | None = None,
    drawn_pairs: Iterable[tuple[Pair, Figures]] = (),
    ledger: dict[str, Any] | None = None,
    refused: Iterable[dict[str, Any]] = (),
    repository_url: str | None = None,
) -> None:
    """Write every file of the site into the (new, empty) folder ``site``: ``drawn_pairs`` from
    :func:`site_pairs`, ``ledger`` the reproduction ledger's entries, ``refused`` the entries left out,
    ``repository_url`` the source repository the pages link to (:func:`check_repository_url`; None: no link)."""
    repository_url = check_repository_url(repository_url)
    site.mkdir(parents=True)
    write_text_atomic(site / "static" / "style.css", (STATIC / "style.css").read_text(encoding="utf-8"))
    write_repository_files(site)
    figures = write_figures(site, submissions, tables, pairs, ends or {})
    sealed = {sub.name: view for sub in submissions if (view := sealed_view(sub, ledger)) is not None}
    write_text_atomic(
        site / "index.html",
        render_index(
            tables,
            submissions,
            toolkit_version=toolkit_version,
            pairs=pairs,
            figures=figures,
            refused=refused,
            ends=ends,
            repository_url=repository_url,
            sealed=sealed,
        ),
    )
    write_table_atomic(site / "hgn_pairs.csv", csv_safe_frame(_pair_frame(pairs)))
    site_date = data_date(submissions)
    written_pairs = write_pair_pages(
        site, drawn_pairs, toolkit_version=toolkit_version, site_date=site_date, repository_url=repository_url
    )
    paged = {pair.name: pair for pair, _ in drawn_pairs}
    for sub in submissions:
        page = site / "submissions" / f"{sub.name}.html"
        generated = write_model_figures(site, sub)
        downloads = copy_predictions(site, sub)
        mine = sorted(n for n, pair in paged.items() if sub.name in (pair.edge, pair.cloud))
        write_text_atomic(
            page,
            render_submission(
                sub,
                tables,
                toolkit_version=toolkit_version,
                generated=generated,
                ledger=ledger,
                downloads=downloads,
                pair_pages=mine if written_pairs else (),
                site_date=site_date,
                repository_url=repository_url,
            ),
        )
        for seed in sub.seeds:
            # nothing is copied byte for byte: the scores as re-scored (or as declared, for a custom split)
            # and the run records as parsed and bounded by validation, written again as JSON
            folder = site / "submissions" / sub.name / seed.name
            write_json_atomic(folder / SCORES_FILE, seed.scores)
            for name, record in seed.records.items():
                write_json_atomic(folder / name, record)
    columns = None
    records = table_records(tables)
    frame = (
        pd.DataFrame.from_records(records, columns=columns)
        if records
        else pd.DataFrame(columns=["table", "rank", "name"])
    )
    write_table_atomic(site / "leaderboard.csv", csv_safe_frame(frame))
    document = leaderboard_document(tables, submissions, toolkit_version=toolkit_version)
    if sealed:  # the sealed tier's numbers, from the maintainer's ledger (docs/leaderboard.md, "Sealed tier")
        document = {**document, "sealed": sealed}
    write_json_atomic(site / "leaderboard.json", document)
    write_text_atomic(site / SITE_MARKER, json.dumps({"format": SITE_FORMAT}) + "\n")


def _site_path(problem: str, submissions_dir: str | Path) -> str:
    """A validation problem as the published index shows it: paths relative to the submissions folder (the
    maintainer's own paths are not published)."""
    root = Path(submissions_dir)
    for prefix in sorted({str(root.resolve()), str(root.absolute()), str(root)}, key=len, reverse=True):
        problem = problem.replace(prefix.rstrip("/") + "/", "")
    return problem


def build_site(
    submissions_dir: str | Path,
    out: str | Path,
    *,
    force: bool = False,
    splits_dir: str | Path | None = None,
    jobs: int | None = None,
    exclude_invalid: bool = False,
    ledger: str | Path | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    repository_url: str | None = None,
) -> BuildResult:
    """Validate the submissions under ``submissions_dir`` and build the site into ``out``.

    Refuses a non-empty ``out`` without ``force``, and with ``force`` replaces only a folder an
    earlier build made.  Raises InvalidSubmissionError listing every problem of every submission
    before writing anything; with ``exclude_invalid`` the refused entries are left out instead and
    listed, with their problems, on the index.  ``ledger``: the reproduction ledger (default
    :data:`spbench.submission.ledger.DEFAULT_LEDGER`).  ``progress(done, total, what)`` as work advances.
    ``repository_url``: the source repository (http or https; checked before anything is read): a
    "repository" link in every page's header, and a bundled baseline's source links to
    ``repository_url/blob/HEAD/<module>``; without it the pages name the module as text.
    """
    repository_url = check_repository_url(repository_url)
    out = Path(out)
    _check_out(out, force)
    # through the module: perf/bench_build.py times the re-scoring by wrapping checks.check_submissions
    jobs = default_jobs() if jobs is None else int(jobs)
    submissions, refused = submission_checks.check_submissions(
        submissions_dir, splits_dir=splits_dir, jobs=jobs, progress=progress
    )
    if refused and not exclude_invalid:
        raise InvalidSubmissionError(
            [p for r in refused for p in r.problems]
            + [
                f"{len(refused)} of {len(refused) + len(submissions)} entries refused; fix them, or build the "
                f"others with {option('exclude_invalid')} (the site then lists the refused ones)"
            ]
        )
    entries = ledgers.read_ledger(None if ledger is None else Path(ledger))
    tables = build_tables(submissions, ledger=entries)  # ranked as in Python: build_tables' paired default
    drawn = site_pairs(
        submissions,
        jobs=jobs,
        progress=None if progress is None else (lambda done, total: progress(done, total, "HGN pairs")),
    )
    loaded_pairs = [pair for pair, _ in drawn]
    pairs = pair_rows(loaded_pairs)
    ends = pair_ends(loaded_pairs)
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out.name}.build-", dir=out.parent))
    try:
        site = work / "site"
        write_site(
            site,
            submissions,
            tables,
            toolkit_version=__version__,
            pairs=pairs,
            ends=ends,
            drawn_pairs=drawn,
            ledger=entries,
            refused=[
                {"name": r.path.name, "problems": [_site_path(p, submissions_dir) for p in r.problems]} for r in refused
            ],
            repository_url=repository_url,
        )
        swap_directory(site, out)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return BuildResult(
        out=out,
        n_submissions=len(submissions),
        n_tables=len(tables),
        n_pairs=len({r["pair"] for r in pairs}),
        refused=tuple(r.path.name for r in refused),
    )
