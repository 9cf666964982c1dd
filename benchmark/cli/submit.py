"""``spbench submit`` (make a leaderboard submission from runs) and
``spbench leaderboard validate|build`` (check submissions, build the static site)."""

from __future__ import annotations

import datetime as dt
import sys
from pathlib import Path
from typing import Any

import click

from spbench import api as _api
from spbench.cli.options import from_config
from spbench.config import LeaderboardConfig
from spbench.errors import InvalidInputError, InvalidSubmissionError


def _parse_date(value: str | None) -> dt.date | None:
    if value is None:
        return None
    try:
        return dt.date.fromisoformat(value)
    except ValueError:
        raise InvalidInputError(f"--date {value!r}: expected YYYY-MM-DD") from None


@click.command("submit")
@click.argument("runs", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False, path_type=Path))
@from_config(
    _api.make_submission,
    "out_root",
    "--out",
    "out_root",
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder of submissions; the entry goes to OUT/NAME.",
)
@click.option("--name", help="Entry name (default: the model's name from run.json).")
@click.option("--author", "authors", multiple=True, help="An author (repeatable; at least one).")
@click.option("--licence", help="Licence of the model and weights, e.g. MIT or CC-BY-4.0.")
@click.option("--url", help="Code or project page (http/https).")
@click.option("--paper", help="Paper link (http/https) or citation.")
@click.option("--description", help="One or two sentences (default: the model's description).")
@click.option("--date", help="Submission date YYYY-MM-DD (default: today).")
@click.option("--model-version", help="Model version, if the runs carry no model metadata.")
@click.option("--parameters", type=int, help="Trainable parameters, if the runs carry no model metadata.")
@click.option(
    "--role",
    "roles",
    multiple=True,
    type=click.Choice(["edge", "cloud"]),
    help="HGN role (repeatable), if the runs carry no model metadata.",
)
@click.option(
    "--uses-focus-point/--no-focus-point",
    default=None,
    help="Whether the model reads the gaze point, if the runs carry no model metadata.",
)
@click.option(
    "--uses-depth/--no-depth", default=None, help="Whether the model reads depth, if the runs carry no model metadata."
)
@click.option("--latency-source", help="'measured' or a device profile name, if the runs carry no metadata.")
@click.option(
    "--custom-split",
    is_flag=True,
    help="Accept scores on splits that are not frozen splits of splits/MANIFEST.json (marked custom).",
)
@click.option(
    "--publish-truth",
    is_flag=True,
    help="With --custom-split: publish each run's split/truth.csv, so the site ranks the entry by the paired "
    "bootstrap and pairs it for HGN (without it: disjoint intervals, no pairs).",
)
@from_config(
    _api.make_submission,
    "max_predictions_mb",
    "--max-predictions-mb",
    type=float,
    help="Copy predictions.parquet when at most this large (its SHA-256 is recorded either way).",
)
@click.option("--force", is_flag=True, help="Replace an existing submission of the same name.")
def submit(
    runs: tuple[Path, ...],
    out_root: Path,
    name: str | None,
    authors: tuple[str, ...],
    licence: str | None,
    url: str | None,
    paper: str | None,
    description: str | None,
    date: str | None,
    model_version: str | None,
    parameters: int | None,
    roles: tuple[str, ...],
    uses_focus_point: bool,
    uses_depth: bool,
    latency_source: str | None,
    custom_split: bool,
    publish_truth: bool,
    max_predictions_mb: float,
    force: bool,
) -> None:
    """Make a leaderboard submission from one run per split seed.

    RUNS are run folders of `spbench evaluate` (runs/NAME-seedN, holding
    scores/scores.json, run.json, model.json) or scores folders of `spbench
    score`. Writes OUT/NAME/submission.yaml and OUT/NAME/seedN/ (scores.json,
    figures, run records, small predictions), validated before anything is
    replaced.

    Example: spbench submit runs/my-model-seed0 runs/my-model-seed1 runs/my-model-seed2
    --author "A. Researcher" --licence MIT --url https://github.com/me/my-model
    """
    overrides = {
        "version": model_version,
        "parameters": parameters,
        "roles": list(roles) or None,
        "uses_focus_point": uses_focus_point,
        "uses_depth": uses_depth,
        "latency_source": latency_source,
    }
    sub = _api.make_submission(
        runs,
        out_root,
        authors=authors,
        licence=licence,
        url=url,
        paper=paper,
        description=description,
        name=name,
        overrides=overrides,
        date=_parse_date(date),
        custom_split=custom_split,
        publish_truth=publish_truth,
        max_predictions_mb=max_predictions_mb,
        overwrite=force,
    )
    seeds = ", ".join(s.name for s in sub.seeds)
    click.echo(f"wrote {sub.path} ({len(sub.seeds)} seed{'s' if len(sub.seeds) != 1 else ''}: {seeds})")
    click.echo(f"check it: spbench leaderboard validate {sub.path.parent}")


@click.group("leaderboard")
def leaderboard() -> None:
    """Validate submissions and build the static leaderboard site."""


#: --jobs of validate and build (re-scoring processes).
_JOBS = click.option(
    "--jobs",
    type=click.IntRange(min=1),
    default=None,
    help="Processes that re-score entries [default: $SPBENCH_JOBS, else the CPUs available]. "
    "Re-scores are cached in $SPBENCH_CACHE/rescore (SPBENCH_RESCORE_CACHE=0 turns it off).",
)


_QUIET = click.option("--quiet", is_flag=True, help="No progress bars.")
_LEDGER = click.option(
    "--ledger",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="The maintainer's reproduction ledger [default: leaderboard/reproductions.json of the toolkit].",
)


class _Progress:
    """``progress(done, total, what)`` for the library, shown as one tqdm bar per stage on stderr
    (elapsed time and time left)."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.bars: dict[str, Any] = {}  # what -> its tqdm bar (tqdm is untyped)

    def __call__(self, done: int, total: int, what: str) -> None:
        if not self.enabled:
            return
        from tqdm import tqdm  # lazy: only a progress bar needs it

        bar = self.bars.get(what)
        if bar is None:
            bar = self.bars[what] = tqdm(total=total, desc=what, unit="task", leave=False, file=sys.stderr)
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


@leaderboard.command("validate")
@click.argument("paths", nargs=-1, type=click.Path(exists=True, file_okay=False, path_type=Path))
@_JOBS
@_LEDGER
@_QUIET
@click.option("--verbose", is_flag=True, help="Also list each number that differs within tolerance.")
def validate(paths: tuple[Path, ...], jobs: int | None, ledger: Path | None, quiet: bool, verbose: bool) -> None:
    """Check submissions: PATHS are submission folders or folders of them (default: submissions/).

    Every frozen-split entry is re-scored from its predictions and each field
    compared with its tolerance (docs/leaderboard.md): a numerical difference
    within tolerance is a note, a larger one a problem.  Every problem of
    every submission is listed (file and field); exit code 2 if there is any.
    """
    progress = _Progress(not quiet)
    try:
        checked = _api.validate_submissions(paths, jobs=jobs, ledger=ledger, progress=progress)
    finally:
        progress.close()
    subs, refused = checked.valid, checked.refused
    for sub in subs:
        rescored = sum(s.rescored for s in sub.seeds)
        notes = [n for s in sub.seeds for n in s.notes]
        click.echo(
            f"ok  {sub.name}  ({', '.join(s.name for s in sub.seeds)}; re-scored {rescored} of "
            f"{len(sub.seeds)}; {checked.status[sub.name]})"
        )
        for note in notes if verbose else notes[:1]:
            click.echo(f"    note: {note}")
        if len(notes) > 1 and not verbose:
            click.echo(f"    ({len(notes) - 1} more note{'s' if len(notes) > 2 else ''}; --verbose lists them)")
    for r in refused:
        click.echo(f"REFUSED  {r.path}", err=True)
    click.echo(f"{len(subs)} submission{'s' if len(subs) != 1 else ''} valid")
    if refused:
        raise InvalidSubmissionError(checked.problems)


@leaderboard.command("pairs")
@from_config(
    _api.compute_hgn_pairs,
    "submissions",
    "--submissions",
    "submissions_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    help="Folder of submissions.",
)
@from_config(
    _api.compute_hgn_pairs,
    "latency",
    "--latency",
    help="Latency profile of the routing analysis (a built-in name or a profile YAML).",
)
def pairs(submissions_dir: Path, latency: str) -> None:
    """Compute the HGN pairs: every edge entry × every cloud entry on the same frozen splits.

    From the entries' published predictions and the frozen splits (no model is
    run); writes SUBMISSIONS/.hgn-pairs/EDGE+CLOUD/pair.json, which the site
    build turns into the HGN table. A pair whose entries' predictions change
    later is refused by the build until it is recomputed.
    """
    written = _api.compute_hgn_pairs(submissions_dir, latency=latency, echo=click.echo)
    click.echo(f"wrote {len(written)} pair{'s' if len(written) != 1 else ''} under {submissions_dir}/.hgn-pairs")


@leaderboard.command("reproduce")
@click.argument("names", nargs=-1, required=True)
@from_config(
    _api.reproduce_submission,
    "submissions",
    "--submissions",
    "submissions_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    help="Folder of submissions.",
)
@_LEDGER
@_QUIET
@click.option(
    "--sealed",
    is_flag=True,
    help="Also run each seed on its sealed draw: the unseen test scenes rendered afresh from your seal "
    '(`spbench seal`), scored for SP beside the frozen SP (docs/leaderboard.md, "Sealed tier").',
)
@click.option(
    "--seal",
    "seal_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="The seal [default: $SPBENCH_SEAL, else ~/.config/spbench/seal.json].",
)
@click.option(
    "--private-catalogue",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="With --sealed: a catalogue file of your own object types (the format of "
    "benchmark/data/catalogue.yaml), added to the sealed draw (docs/dataset.md).",
)
def reproduce(
    names: tuple[str, ...],
    submissions_dir: Path,
    ledger: Path | None,
    quiet: bool,
    sealed: bool,
    seal_path: Path | None,
    private_catalogue: Path | None,
) -> None:
    """Run the plugins of the submissions NAMES again on their frozen splits (the maintainer's check).

    Each seed's run.json names the model spec, options and seed. The new
    predictions are compared with the submitted ones (largest absolute
    difference in probability at most 1e-5); the result is written to
    ledger, and the site marks the entry "reproduced" while its
    predictions stay those that were checked (else "self-reported"). The record
    goes to the maintainer's ledger (--ledger), keyed by the entry's content
    hash; nothing in a submission folder can grant the tier. A run whose
    model process was not sandboxed (run.json) grants no tier; the line says why.
    With --sealed each seed also runs on the frozen split's unseen types rendered
    from your seal (and --private-catalogue types): the ledger records sealed
    SP beside frozen SP, and the site flags a frozen score above the sealed one
    by more than their paired interval (memorised or leaked).
    Renders GraspSynth if it is not cached; needs the plugin's extras.
    """
    failed = []
    for name in names:
        record = _api.reproduce_submission(
            name,
            submissions=submissions_dir,
            progress=not quiet,
            echo=click.echo,
            ledger=ledger,
            sealed=sealed,
            seal=seal_path,
            private_catalogue=private_catalogue,
        )
        why = "" if record["reproduced"] else f": {record.get('reason') or 'other predictions'}"
        click.echo(
            f"{name}: {'reproduced' if record['reproduced'] else 'NOT reproduced'}{why} "
            f"(recorded in {record['ledger']} under {record['content_sha256'][:12]}…)"
        )
        if not record["reproduced"]:
            failed.append(name)
    if failed:
        raise SystemExit(1)


@leaderboard.command("build")
@from_config(
    _api.build_leaderboard,
    "submissions",
    "--submissions",
    "submissions_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    help="Folder of submissions.",
)
@from_config(
    _api.build_leaderboard,
    "out",
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    help="Site folder (index.html, one page per submission, leaderboard.csv/json).",
)
@click.option("--force", is_flag=True, help="Replace an earlier site in --out.")
@click.option(
    "--exclude-invalid",
    is_flag=True,
    help="Build the site without the entries that fail validation, and list them with their problems "
    "on the index (default: refuse to build, naming every problem).",
)
@click.option(
    "--repository-url",
    "repository_url",
    default=None,
    metavar="URL",
    help="The source repository (http or https), e.g. https://github.com/OWNER/spbench: a 'repository' link "
    "in every page's header, and a bundled baseline's source links to URL/blob/HEAD/<module> (default: no "
    "link; the module is named as text).",
)
@_JOBS
@_LEDGER
@_QUIET
def build(
    submissions_dir: Path,
    out_dir: Path,
    force: bool,
    exclude_invalid: bool,
    repository_url: str | None,
    jobs: int | None,
    ledger: Path | None,
    quiet: bool,
) -> None:
    """Build the static leaderboard site from validated submissions.

    Every number shown is recomputed from the entries' predictions and the
    frozen splits, or labelled as the submitter's declaration (latency).
    The site is written to a temporary folder and renamed onto --out, so a
    failed build leaves an earlier site untouched.
    """
    config = LeaderboardConfig(
        overwrite=force, jobs=jobs, exclude_invalid=exclude_invalid, repository_url=repository_url, ledger=ledger
    )
    progress = _Progress(not quiet)
    try:
        result = _api.build_leaderboard(submissions_dir, out_dir, config, progress=progress)
    finally:
        progress.close()
    for name in result.refused:
        click.echo(f"left out (invalid): {name}; the index lists its problems", err=True)
    subs = f"{result.n_submissions} submission{'s' if result.n_submissions != 1 else ''}"
    tables = f"{result.n_tables} table{'s' if result.n_tables != 1 else ''}"
    click.echo(
        f"wrote {result.out / 'index.html'}: {subs}, {tables}, {result.n_pairs} HGN "
        f"pair{'s' if result.n_pairs != 1 else ''} (also leaderboard.csv, hgn_pairs.csv, leaderboard.json)"
    )
