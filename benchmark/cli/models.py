"""``spbench models``: list registered models, write a new plugin, check one."""

from __future__ import annotations

import re
import traceback
from pathlib import Path

import click
import numpy as np

from spbench.cli.evaluate import parse_options
from spbench.errors import OutputExistsError, PluginError, SpbenchError
from spbench.io import write_text_atomic
from spbench.plugin import LEARNED_VOCABULARY, Batch, ModelMetadata, check_model, metadata_problems
from spbench.run.child import _DictOutput, _to_numpy
from spbench.run.registry import ENTRY_POINT_GROUP, list_models, load_model, load_object
from spbench.run.validate import _validate_batch
from spbench.vocabulary import default_vocabulary, load_vocabulary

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


def synthetic_batch(n: int, resolution: tuple[int, int] | None, rng: np.random.Generator):
    """``n`` random RGB images (64×64 unless the model declares a resolution) and focus points."""
    h, w = resolution or (64, 64)
    images = rng.integers(0, 256, size=(n, h, w, 3), dtype=np.uint8)
    focus = rng.uniform(0.2, 0.8, size=(n, 2)).astype(np.float32)
    return Batch(
        images=images,
        focus=focus,
        sample_ids=tuple(f"synthetic-{i}" for i in range(n)),
        depth=rng.uniform(0.2, 1.5, size=(n, h, w)).astype(np.float32),
    )


def check_plugin(spec: str, *, n: int = 4, options: dict | None = None, seed: int = 0, vocabulary=None) -> dict:
    """Load ``spec``, run it on ``n`` synthetic images (as one batch and one by one), validate.

    Returns a summary dict; raises PluginError / InvalidPredictionsError on failure.
    """
    model = load_model(spec, **(options or {}))
    metadata = check_model(model, source=f"model {spec!r}")
    # a model that learns its vocabulary in fit answers v1's K until then
    declared = metadata.vocabulary if metadata.vocabulary != LEARNED_VOCABULARY else None
    vocab = vocabulary or (load_vocabulary(declared) if declared else default_vocabulary())
    rng = np.random.default_rng(seed)
    batch = synthetic_batch(n, metadata.input_resolution, rng)
    if not metadata.uses_depth:
        batch = Batch(images=batch.images, focus=batch.focus, sample_ids=batch.sample_ids)

    def run(b, what):
        try:
            output = model.predict(b)
        except Exception as exc:
            tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)).rstrip()
            raise PluginError(
                [f"model {metadata.name!r} raised {type(exc).__name__}: {exc} on {what}", f"model traceback:\n{tb}"]
            ) from None
        if isinstance(output, dict):
            output = _DictOutput(**output)
        if not hasattr(output, "probs"):
            raise PluginError(
                f"model {metadata.name!r}: predict returned a {type(output).__name__} on {what}; "
                "expected ModelOutput(probs=..., features=None, latency_ms=None)"
            )
        payload = {k: _to_numpy(getattr(output, k, None)) for k in ("probs", "features", "latency_ms", "sample_ids")}
        return _validate_batch(
            payload, b.sample_ids, n_classes=vocab.n_classes, source=f"model {metadata.name!r}, {what}"
        )

    full = run(batch, f"a batch of {n} synthetic images")
    singles = [
        run(
            Batch(
                images=batch.images[i : i + 1],
                focus=batch.focus[i : i + 1],
                sample_ids=batch.sample_ids[i : i + 1],
                depth=None if batch.depth is None else batch.depth[i : i + 1],
            ),
            f"synthetic image {i} alone",
        )
        for i in range(n)
    ]
    single_probs = np.concatenate([s.probs for s in singles])
    batch_independent = bool(np.allclose(single_probs, full.probs, atol=1e-4))
    return {
        "metadata": metadata.model_dump(mode="json"),
        "n_images": n,
        "features": None if full.features is None else int(full.features.shape[1]),
        "latency_ms": full.latency_ms is not None,
        "batch_independent": batch_independent,
        "trainable": __import__("spbench.plugin", fromlist=["is_trainable"]).is_trainable(model),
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
                obj = load_object(entry.name)
                meta = getattr(obj, "metadata", None)
                parsed, problems = metadata_problems(meta, source=entry.name)
                line += "  " + (
                    f"roles={','.join(parsed.roles)} params={parsed.parameters:,} latency={parsed.latency_source}"
                    if parsed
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
