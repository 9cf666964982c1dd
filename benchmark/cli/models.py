"""``spbench models``: list registered models, write a new plugin, check one."""

from __future__ import annotations

from pathlib import Path

import click

from spbench import api as _api
from spbench.cli.evaluate import parse_options
from spbench.cli.options import from_config
from spbench.errors import PluginError

ENTRY_POINT_GROUP = _api.MODEL_ENTRY_POINT_GROUP


@click.group("models")
def models() -> None:
    """List, create and check model plugins."""


@models.command("list")
@click.option(
    "--details",
    is_flag=True,
    help="Also load each model (in a model process) and show its metadata and its options: type, default, meaning.",
)
def list_command(details: bool) -> None:
    """Bundled and installed models (entry-point group spbench.models)."""
    entries = _api.list_models(details=details)
    if not entries:
        click.echo(
            f"no registered models. Register one with an entry point in group {ENTRY_POINT_GROUP!r}, "
            "or pass 'path/to/file.py:Class' to spbench evaluate"
        )
        return
    width = max(len(e.name) for e in entries)
    for entry in entries:
        line = f"{entry.name:<{width}}  {entry.source:<12}  {entry.target}"
        if details and entry.load_error is not None:
            line += f"  (cannot load: {entry.load_error})"
        elif details:
            meta = entry.metadata
            line += "  " + (
                f"roles={','.join(meta['roles'])} params={meta['parameters']:,} latency={meta['latency_source']}"
                if meta
                else "; ".join(entry.problems)
            )
        click.echo(line)
        if details:
            for o in entry.options:  # read in the model process, like the metadata
                default = "required" if o.get("default") is None else f"default {o['default']}"
                click.echo(f"    -o {o['name']}: {o['type']}, {default}" + (f"; {o['help']}" if o.get("help") else ""))


@models.command("new")
@click.argument("name")
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="File to write (default: NAME.py with dashes as underscores, in the current folder).",
)
@click.option("--force", is_flag=True, help="Overwrite an existing file.")
def new_command(name: str, out_path: Path | None, force: bool) -> None:
    """Write a commented minimal plugin NAME that passes `spbench models check`."""
    path = _api.new_plugin(name, out_path, overwrite=force)
    click.echo(f"wrote {path}\ncheck it with: spbench models check {path}:{_api.plugin_class_name(name)}")


@models.command("check")
@click.argument("spec")
@from_config(_api.check_model, "n", "--images", "n", type=int, help="Synthetic images to try.")
@click.option(
    "--option",
    "-o",
    "options",
    multiple=True,
    metavar="KEY=VALUE",
    help="Constructor argument for the model (repeatable).",
)
def check_command(spec: str, n: int, options: tuple[str, ...]) -> None:
    """Validate the plugin SPEC on a few synthetic images.

    Loads it, checks its metadata, runs predict() on one batch and on each
    image alone, and validates every output (PROTOCOL §3).
    """
    if n < 1:
        raise PluginError("--images must be at least 1")
    summary = _api.check_model(spec, n=n, options=parse_options(options))
    meta = summary["metadata"]
    click.echo(
        f"{meta['name']} {meta['version']}: {meta['parameters']:,} parameters, roles "
        f"{', '.join(meta['roles'])}, input {meta['input_resolution'] or 'native size'}, "
        f"latency {meta['latency_source']}"
    )
    click.echo(
        f"  features: {summary['features'] or 'none'} dimensions; trainable: {'yes' if summary['trainable'] else 'no'}"
    )
    if not summary["batch_independent"]:
        click.echo(
            "  warning: a sample's probabilities depend on the rest of its batch "
            "(batch-1 latency runs will differ from batched predictions)"
        )
    click.echo(f"ok: {spec} follows the plugin contract")
