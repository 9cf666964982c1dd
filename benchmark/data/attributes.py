"""Auxiliary attribute corpus: shape and size labels, never grasp labels.

It stands in for the broad pretraining a vision-language model has had: many
more object types than the benchmark's (procedural ones drawn from the same
shape families over wide size ranges), plus the benchmark's own types, each
rendered like GraspSynth scenes and labelled with shape family, has-handle
and bounding-box extents in cm.  The table has no ``grasp_type`` column and
its ``objects`` JSON carries no grasp labels, so it is allowed pretraining
data for every split: no grasp label of an unseen type can leak through it.
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from spbench.data.catalogue import (
    MATERIALS,
    PATTERNS,
    Appearance,
    Catalogue,
    ObjectType,
    Part,
    load_catalogue,
    size_attributes,
)
from spbench.data.graspsynth import GenerationConfig, _png, _renderer, default_workers
from spbench.data.scenes import sample_gaze, sample_scene
from spbench.io import prepare_output_dir, write_json_atomic, write_table_atomic
from spbench.system.spawn import spawn_context  # spawned without re-importing the caller's __main__

CORPUS_VERSION = "graspsynth-attributes-1.0"

# Templates: shape family -> (dimension ranges in cm over the whole corpus, parts).
_TEMPLATES: dict[str, tuple[dict[str, tuple[float, float]], list[Part]]] = {
    "cylinder": (
        {"diameter": (0.8, 14.0), "height": (1.0, 30.0)},
        [Part("body", "cylinder", ("diameter", "height"), ("0", "0", "height/2"), 0)],
    ),
    "capped_cylinder": (
        {"diameter": (1.5, 12.0), "height": (4.0, 30.0)},
        [
            Part("body", "cylinder", ("diameter", "height*0.85"), ("0", "0", "height*0.425"), 0),
            Part("cap", "cylinder", ("diameter*0.6", "height*0.15"), ("0", "0", "height*0.925"), 1),
        ],
    ),
    "rod": (
        {"diameter": (0.4, 6.0), "length": (5.0, 40.0)},
        [Part("rod", "cylinder", ("diameter", "length"), ("0", "0", "diameter/2"), 0, "x")],
    ),
    "sphere": ({"diameter": (0.6, 16.0)}, [Part("ball", "sphere", ("diameter",), ("0", "0", "diameter/2"), 0)]),
    "disk": (
        {"diameter": (1.0, 16.0), "thickness": (0.1, 3.0)},
        [Part("disk", "cylinder", ("diameter", "thickness"), ("0", "0", "thickness/2"), 0)],
    ),
    "plate": (
        {"length": (2.0, 35.0), "width": (1.0, 25.0), "thickness": (0.1, 4.0)},
        [Part("plate", "box", ("length", "width", "thickness"), ("0", "0", "thickness/2"), 0)],
    ),
    "box": (
        {"width": (1.0, 20.0), "depth": (1.0, 15.0), "height": (1.0, 25.0)},
        [Part("box", "box", ("width", "depth", "height"), ("0", "0", "height/2"), 0)],
    ),
    "handled_cup": (
        {"diameter": (5.0, 12.0), "height": (4.0, 18.0)},
        [
            Part("body", "cylinder", ("diameter", "height"), ("0", "0", "height/2"), 0),
            Part("handle_top", "box", ("2.4", "1.0", "0.8"), ("diameter/2+1.0", "0", "height*0.8"), 1),
            Part("handle_bottom", "box", ("2.4", "1.0", "0.8"), ("diameter/2+1.0", "0", "height*0.3"), 1),
            Part("handle_side", "box", ("0.8", "1.0", "height*0.5+0.8"), ("diameter/2+2.0", "0", "height*0.55"), 1),
        ],
    ),
    "bladed_tool": (
        {"length": (10.0, 35.0), "width": (1.5, 9.0)},
        [
            Part("handle", "box", ("length*0.45", "2.0", "1.6"), ("-length*0.275", "0", "0.8"), 0),
            Part("blade", "box", ("length*0.55", "width", "0.2"), ("length*0.225", "0", "0.3"), 1),
        ],
    ),
}

_FAMILY_OF = {"capped_cylinder": "cylinder"}  # label family of a template


def auxiliary_types(n_types: int = 150, seed: int = 0) -> tuple[ObjectType, ...]:
    """``n_types`` procedural object types: a template, a narrow size range inside the
    template's wide range (log-uniform centre, +-12 %), a random palette and material."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(CORPUS_VERSION.encode())]))
    families = list(_TEMPLATES)
    out = []
    for k in range(n_types):
        fam = families[k % len(families)]
        ranges, parts = _TEMPLATES[fam]
        drawn: list[tuple[str, float, float]] = []
        for name, (lo, hi) in ranges.items():
            centre = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
            drawn.append((name, round(centre * 0.88, 3), round(centre * 1.12, 3)))
        dims = tuple(drawn)
        if fam in ("rod", "bladed_tool"):  # keep rods and tools longer than thick
            d = {n: (a, b) for n, a, b in dims}
            if fam == "rod" and d["diameter"][1] * 2.5 > d["length"][0]:
                dims = (
                    ("diameter", d["diameter"][0], d["diameter"][1]),
                    ("length", d["diameter"][1] * 3, d["diameter"][1] * 3.5),
                )
        palette = tuple("#{:02x}{:02x}{:02x}".format(*rng.integers(20, 236, 3)) for _ in range(2))
        appearance = Appearance(
            palette, str(PATTERNS[rng.integers(len(PATTERNS))]), str(MATERIALS[rng.integers(len(MATERIALS))])
        )
        out.append(ObjectType(f"aux_{fam}_{k:03d}", "", _FAMILY_OF.get(fam, fam), dims, tuple(parts), appearance, ""))
    return tuple(out)


def corpus_types(n_types: int = 150, seed: int = 0, include_benchmark_types: bool = True) -> Catalogue:
    """The corpus' object types (procedural + optionally the benchmark's), grasp labels removed."""
    types = list(auxiliary_types(n_types, seed))
    if include_benchmark_types:
        types += [replace(o, grasp_type="", reasoning="") for o in load_catalogue().object_types]
    return Catalogue(CORPUS_VERSION, "v1", {}, tuple(types))


#: One worker's share of the corpus: (n_types, seed, include_benchmark_types, per_type, resolution,
#: object type names, output folder).
_CorpusJob = tuple[int, int, bool, int, int, list[str], str]


def _corpus_job(args: _CorpusJob) -> list[dict[str, Any]]:
    n_types, seed, include, per_type, resolution, names, out_dir = args
    cat = corpus_types(n_types, seed, include)
    config = GenerationConfig(size="small", seed=seed, resolution=resolution, off_target_share=0.0)
    rows = []
    for name in names:
        obj = cat.get(name)
        for i in range(per_type):
            rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(name.encode()), i, 7]))
            for _ in range(20):
                draw = sample_scene(cat, obj, config, rng)
                result = _renderer().render(draw.scene)
                target = result.instance == 1
                if target.any():
                    break
            gx, gy = sample_gaze(target, draw.scene.camera.fov_deg, rng, off_target=False)
            sid = f"aux1-{name}-{i:04d}"
            rel = f"images/{name}/{sid}.png"
            _png(Path(out_dir) / rel, result.rgb)
            rows.append(
                {
                    "sample_id": sid,
                    "image": rel,
                    "object_type": name,
                    "benchmark_type": not name.startswith("aux_"),
                    "shape_family": obj.shape_family,
                    "has_handle": obj.has_handle,
                    **size_attributes(obj, draw.dims),
                    "dims_cm": json.dumps({k: round(v, 3) for k, v in draw.dims.items()}),
                    "gaze_x": gx,
                    "gaze_y": gy,
                    "objects": json.dumps([{"object_type": o.object_type} for o in draw.scene.objects]),
                    "corpus_version": CORPUS_VERSION,
                }
            )
    return rows


def generate_attribute_corpus(
    out: str | Path,
    *,
    n_types: int = 150,
    per_type: int = 8,
    resolution: int = 128,
    seed: int = 0,
    include_benchmark_types: bool = True,
    workers: int | None = None,
    progress: bool = True,
    force: bool = False,
) -> Path:
    """Render the corpus into ``out`` (``metadata.parquet`` + ``images/``); deterministic in ``seed``."""
    out = prepare_output_dir(out, force=force)
    cat = corpus_types(n_types, seed, include_benchmark_types)
    names = list(cat.names)
    groups = [names[k : k + 8] for k in range(0, len(names), 8)]
    jobs = [(n_types, seed, include_benchmark_types, per_type, resolution, g, str(out)) for g in groups]
    workers = workers or default_workers()
    rows = []
    with tqdm(total=len(names) * per_type, unit="img", desc="attribute corpus", disable=not progress) as bar:
        results: Iterator[list[dict[str, Any]]]
        if workers == 1:
            results = map(_corpus_job, jobs)
        else:
            pool = spawn_context().Pool(workers)
            results = pool.imap(_corpus_job, jobs)
        for r in results:
            rows += r
            bar.update(len(r))
        if workers != 1:
            pool.close()
            pool.join()
    frame = pd.DataFrame(rows)
    write_table_atomic(out / "metadata.parquet", frame)
    write_json_atomic(
        out / "corpus.json",
        {
            "corpus_version": CORPUS_VERSION,
            "n_types": len(names),
            "n_procedural_types": n_types,
            "per_type": per_type,
            "resolution": resolution,
            "seed": seed,
            "include_benchmark_types": include_benchmark_types,
            "n_samples": len(frame),
            "grasp_labels": False,
        },
    )
    return out
