"""``spbench aggregate``: one model's scores over split seeds, as mean ± std."""

from __future__ import annotations

import json
from pathlib import Path

import click
import pandas as pd

from spbench.errors import InvalidInputError, OutputExistsError
from spbench.io import write_json_atomic, write_table_atomic
from spbench.scoring.aggregate import HEADLINE, aggregate_scores


def _read(path: Path) -> dict:
    target = path / "scores.json" if path.is_dir() else path
    if not target.is_file():
        raise InvalidInputError(f"{path}: no scores.json (run `spbench score` first)")
    try:
        return json.loads(target.read_text())
    except json.JSONDecodeError as exc:
        raise InvalidInputError(f"{target}: not valid JSON ({exc})") from None


@click.command("aggregate")
@click.argument("scores", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Write the per-seed table and mean ± std as JSON (CSV beside it).",
)
@click.option("--force", is_flag=True, help="Overwrite an existing --out.")
def aggregate(scores, out_path, force):
    """Aggregate SCORES (scores.json files or score directories, one per split seed)."""
    names = [str(p) for p in scores]
    rows, summary = aggregate_scores([_read(p) for p in scores], names)
    table = pd.DataFrame(rows)
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        click.echo(table.drop(columns=["split_hash"]).to_string(index=False, float_format="%.3f"))
    for col, _ in HEADLINE:
        s = summary[col]
        text = (
            "n/a"
            if s["n_seeds"] == 0
            else f"{s['mean']:.3f} ± {s['std']:.3f}"
            if s["n_seeds"] > 1
            else f"{s['mean']:.3f} (one seed)"
        )
        click.echo(f"{col:<30} {text}  over {s['n_seeds']} seeds")
    if out_path:
        if out_path.exists() and not force:
            raise OutputExistsError(f"{out_path}: exists; pass --force to overwrite")
        write_table_atomic(out_path.with_suffix(".csv"), table)
        write_json_atomic(out_path, {"seeds": rows, "mean_std": summary})
