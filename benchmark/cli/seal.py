"""``spbench seal``: make the maintainer's seal, the secret the sealed test scenes are drawn from."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("seal")
@click.option(
    "--path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Where to write it [default: $SPBENCH_SEAL, else ~/.config/spbench/seal.json]; never inside the "
    "toolkit's folders or the data cache.",
)
@click.option("--force", is_flag=True, help="Replace an existing seal with a new secret (sealed draws change).")
def seal(path: Path | None, force: bool) -> None:
    """Make a seal: 256 random bits in a file only you can read (mode 0600).

    `spbench leaderboard reproduce NAME --sealed` renders each frozen split's
    unseen test scenes afresh from it, so no file in the package or cache and
    no rendering with public seeds holds them (docs/leaderboard.md, "Sealed
    tier"). Keep it outside the repository and back it up privately; an
    existing seal is never replaced without --force.
    """
    from spbench import api  # lazy: `spbench --help` stays cheap

    made = api.make_seal(path, overwrite=force)
    click.echo(f"wrote {made.path} (seal {made.seal_id}, mode 0600); keep it private and outside the repository")
