"""The plugin ``spbench models new`` writes: a commented minimal model that passes ``spbench models check``.

It is also the example of docs/plugins.md, shown there verbatim (tests/test_cli_models.py).
"""

from __future__ import annotations

import re
from pathlib import Path

from spbench.errors import OutputExistsError, PluginError
from spbench.io import write_text_atomic
from spbench.plugin import ModelMetadata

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


def write_plugin(name: str, path: Path | None = None, *, overwrite: bool = False) -> Path:
    """Write the minimal plugin ``name`` to ``path`` (default ``NAME.py``, dashes as underscores, in the current
    folder) and return the path; an existing file is kept unless ``overwrite``."""
    try:
        ModelMetadata(name=name, parameters=0, roles=("edge",))
    except Exception:
        raise PluginError(
            f"model name {name!r}: use letters, digits, '_', '.', '-' (starting with a letter or digit)"
        ) from None
    target = path or Path(re.sub(r"[^A-Za-z0-9_]", "_", name) + ".py")
    if target.exists() and not overwrite:
        raise OutputExistsError(f"{target}: exists; pass --force to overwrite it or choose --out")
    write_text_atomic(target, render_template(name, str(target)))
    return target
