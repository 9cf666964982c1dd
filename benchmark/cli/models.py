"""``spbench models``: list registered models, write a new plugin, check one."""

from __future__ import annotations

import re
from pathlib import Path

import click
import numpy as np

from spbench.cli.evaluate import parse_options
from spbench.errors import OutputExistsError, PluginError, SpbenchError
from spbench.io import write_text_atomic
from spbench.plugin import LEARNED_VOCABULARY, ModelMetadata
from spbench.run.child import synthetic_batch  # noqa: F401 (its old home; tests import it from here)
from spbench.run.process import DEFAULT_LOAD_TIMEOUT, ModelProcess, describe_model
from spbench.run.registry import ENTRY_POINT_GROUP, _normalise_spec, check_spec, list_models
from spbench.run.validate import _validate_batch
from spbench.vocabulary import default_vocabulary, load_vocabulary

#: Seconds the synthetic predictions of ``spbench models check`` may take.
DEFAULT_CHECK_TIMEOUT = 300.0

#: The minimal plugin written by ``spbench models new`` (also the example in docs/plugins.md).
TEMPLATE = '''\
"""{name}: a minimal spbench model plugin.

Check it:    spbench models check {file}:{cls}
Evaluate it: spbench evaluate {file}:{cls} --dataset graspsynth-v1 --split seed0 --out runs/{name}
"""

import numpy as np

from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput

K = 13  # grasp types of vocabulary v1; probability columns follow its order


class {cls}(GraspModel):
    metadata = ModelMetadata(
        name="{name}",  # unique name shown in tables
        version="0.1.0",
        parameters=6 * K,           # trainable parameters (here: the weight matrix)
        roles=("edge",),            # "edge", "cloud" or both
        input_resolution=(64, 64),  # (height, width) the runner resizes images to
        uses_focus_point=True,      # reads batch.focus, the normalised gaze (x, y)
        latency_source="measured",  # or the name of a device profile
    )

    def __init__(self, seed: int = 0):
        # Replace with your network; load weights from local files only.
        self.weights = np.random.default_rng(seed).normal(size=(6, K))

    def predict(self, batch: Batch) -> ModelOutput:
        images = batch.images.astype(np.float64) / 255.0  # (B, 64, 64, 3) RGB
        x = np.concatenate([images.mean(axis=(1, 2)), batch.focus, np.ones((len(batch), 1))], axis=1)
        logits = x @ self.weights  # (B, K); never sees labels or object names
        probs = np.exp(logits - logits.max(axis=1, keepdims=True))
        probs /= probs.sum(axis=1, keepdims=True)  # rows must sum to 1: no renormalising later
        return ModelOutput(probs=probs, features=x)  # features (B, D) are optional
'''


def class_name(name: str) -> str:
    """``my-model`` -> ``MyModel``."""
    parts = [p for p in re.split(r"[^A-Za-z0-9]+", name) if p]
    text = "".join(p[:1].upper() + p[1:] for p in parts) or "Model"
    return text if text[0].isalpha() else "Model" + text


def render_template(name: str, file: str) -> str:
    """The plugin source for model ``name`` saved as ``file``."""
    return TEMPLATE.format(name=name, file=file, cls=class_name(name))


def check_plugin(spec: str, *, n: int = 4, options: dict | None = None, seed: int = 0, vocabulary=None) -> dict:
    """Load ``spec`` in a model process (its sandbox where the machine has one; never in this process), run
    it on ``n`` synthetic images there (as one batch and one by one) and validate the outputs here.

    Returns a summary dict; raises PluginError / InvalidPredictionsError on failure.
    """
    check_spec(spec)
    proc = ModelProcess(_normalise_spec(spec), dict(options or {}), seed=seed, load_timeout=DEFAULT_LOAD_TIMEOUT)
    try:
        metadata = ModelMetadata.model_validate(proc.metadata)
        proc.send("check", n, seed)
        message = proc.receive(DEFAULT_CHECK_TIMEOUT, doing="predicting synthetic images")
    finally:
        proc.close()
    if message[0] == "error":
        raise PluginError([f"model {metadata.name!r} failed on synthetic images", f"model traceback:\n{message[2]}"])
    _, full_payload, single_payloads, ids, trainable = message
    # a model that learns its vocabulary in fit answers v1's K until then
    declared = metadata.vocabulary if metadata.vocabulary != LEARNED_VOCABULARY else None
    vocab = vocabulary or (load_vocabulary(declared) if declared else default_vocabulary())

    def validated(payload: dict, sample_ids, what: str):
        if "error" in payload:
            trace = [f"model traceback:\n{payload['traceback']}"] if payload.get("traceback") else []
            raise PluginError([payload["error"], *trace])
        source = f"model {metadata.name!r}, {what}"
        return _validate_batch(payload, tuple(sample_ids), n_classes=vocab.n_classes, source=source)

    full = validated(full_payload, ids, f"a batch of {n} synthetic images")
    singles = [validated(p, ids[i : i + 1], f"synthetic image {i} alone") for i, p in enumerate(single_payloads)]
    single_probs = np.concatenate([s.probs for s in singles])
    batch_independent = bool(np.allclose(single_probs, full.probs, atol=1e-4))
    return {
        "metadata": metadata.model_dump(mode="json"),
        "n_images": n,
        "features": None if full.features is None else int(full.features.shape[1]),
        "latency_ms": full.latency_ms is not None,
        "batch_independent": batch_independent,
        "trainable": bool(trainable),
        "sandbox": proc.sandbox,
    }


@click.group("models")
def models():
    """List, create and check model plugins."""


@models.command("list")
@click.option("--details", is_flag=True, help="Also load each model and show its metadata.")
def list_command(details):
    """Bundled and installed models (entry-point group spbench.models)."""
    entries = list_models()
    if not entries:
        click.echo(
            f"no registered models. Register one with an entry point in group {ENTRY_POINT_GROUP!r}, "
            "or pass 'path/to/file.py:Class' to spbench evaluate"
        )
        return
    width = max(len(e.name) for e in entries)
    for entry in entries:
        line = f"{entry.name:<{width}}  {entry.source:<12}  {entry.target}"
        if details:
            try:
                meta, problems = describe_model(entry.target)  # imported in a model process, never here
                line += "  " + (
                    f"roles={','.join(meta['roles'])} params={meta['parameters']:,} latency={meta['latency_source']}"
                    if meta
                    else "; ".join(problems)
                )
            except SpbenchError as err:
                line += f"  (cannot load: {err.problems[0].splitlines()[0]})"
        click.echo(line)


@models.command("new")
@click.argument("name")
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="File to write (default: NAME.py with dashes as underscores, in the current folder).",
)
@click.option("--force", is_flag=True, help="Overwrite an existing file.")
def new_command(name, out_path, force):
    """Write a commented minimal plugin NAME that passes `spbench models check`."""
    try:
        ModelMetadata(name=name, parameters=0, roles=("edge",))
    except Exception:
        raise PluginError(
            f"model name {name!r}: use letters, digits, '_', '.', '-' (starting with a letter or digit)"
        ) from None
    path = out_path or Path(re.sub(r"[^A-Za-z0-9_]", "_", name) + ".py")
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: exists; pass --force to overwrite it or choose --out")
    write_text_atomic(path, render_template(name, str(path)))
    click.echo(f"wrote {path}\ncheck it with: spbench models check {path}:{class_name(name)}")


@models.command("check")
@click.argument("spec")
@click.option("--images", "n", type=int, default=4, show_default=True, help="Synthetic images to try.")
@click.option(
    "--option",
    "-o",
    "options",
    multiple=True,
    metavar="KEY=VALUE",
    help="Constructor argument for the model (repeatable).",
)
def check_command(spec, n, options):
    """Validate the plugin SPEC on a few synthetic images.

    Loads it, checks its metadata, runs predict() on one batch and on each
    image alone, and validates every output (PROTOCOL §3).
    """
    if n < 1:
        raise PluginError("--images must be at least 1")
    summary = check_plugin(spec, n=n, options=parse_options(options))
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
