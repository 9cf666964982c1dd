"""``spbench aggregate``: one model's scores over split seeds, as mean ± std."""

from __future__ import annotations

from pathlib import Path

import click
import pandas as pd

from spbench.api import HEADLINE
from spbench.api import aggregate as api_aggregate


@click.command("aggregate")
@click.argument("scores", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Write the per-seed table and mean ± std as JSON (CSV beside it).",
)
@click.option("--force", is_flag=True, help="Overwrite an existing --out.")
def aggregate(scores: tuple[Path, ...], out_path: Path | None, force: bool) -> None:
    """Aggregate SCORES (scores.json files or score directories, one per split seed)."""
    result = api_aggregate(scores, out=out_path, overwrite=force)
    summary = result.summary
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        click.echo(result.to_frame().drop(columns=["split_hash"]).to_string(index=False, float_format="%.3f"))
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
