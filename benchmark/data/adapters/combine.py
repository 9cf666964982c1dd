"""The paper's dataset mix (§4.1) over two manifests.

Grasp-HGN mixes HANDSv2 (primary) and MDS-1 (secondary): "among the common
object classes from the two datasets, the grasp type for the ones from MDS-1
that had a different grasp type for the same object were replaced by their
corresponding grasp type from HANDSv2".  :func:`mix_samples` implements that
rule (``rule="primary"``) for any two normalised sample tables, and the
strict alternative (``rule="strict"``: a common object type with different
grasp types is an error).  Object types match by name, optionally through an
alias table (secondary name → primary name).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from spbench.data.adapters.manifest import GraspMapping, InvalidManifestError, load_manifest, normalise_manifest
from spbench.errors import OutputExistsError
from spbench.io import to_jsonable, write_table_atomic, write_text_atomic

RULES = ("primary", "strict")


def mix_samples(
    primary: pd.DataFrame,
    secondary: pd.DataFrame,
    *,
    rule: str = "primary",
    aliases: Mapping[str, str] | None = None,
    names: tuple[str, str] = ("a", "b"),
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Concatenate two normalised sample tables under the §4.1 rule.

    Returns ``(mixed, report)``.  ``mixed`` has a ``source`` column (``names``)
    and sample ids prefixed ``{name}:`` so they stay unique; ``source_grasp_type``
    keeps each row's original grasp id.  ``report["relabelled"]`` lists every
    secondary object type whose grasp type was replaced, with old and new types.
    """
    if rule not in RULES:
        raise InvalidManifestError(f"unknown mix rule {rule!r}; expected one of {', '.join(RULES)}")
    aliases = dict(aliases or {})
    a = primary.copy()
    b = secondary.copy()
    b["object_type"] = b["object_type"].map(lambda o: aliases.get(o, o))
    grasp_a = a.groupby("object_type")["grasp_type"].first().to_dict()
    grasp_b = b.groupby("object_type")["grasp_type"].first().to_dict()
    common = sorted(set(grasp_a) & set(grasp_b))
    differing = [o for o in common if grasp_a[o] != grasp_b[o]]
    if differing and rule == "strict":
        details = "; ".join(f"{o!r}: {grasp_a[o]} vs {grasp_b[o]}" for o in differing[:5])
        raise InvalidManifestError(
            f"{len(differing)} common object type(s) have different grasp types ({details}); use rule "
            "'primary' (the paper's §4.1 rule) or rename them with an alias table"
        )
    for frame, name in ((a, names[0]), (b, names[1])):
        frame["source_grasp_type"] = frame["grasp_type"]
        frame.insert(0, "source", name)
        frame["sample_id"] = name + ":" + frame["sample_id"].astype(str)
    if differing:
        mask = b["object_type"].isin(differing)
        b.loc[mask, "grasp_type"] = b.loc[mask, "object_type"].map(grasp_a)
    mixed = pd.concat([a, b], ignore_index=True, sort=False)
    report = {
        "rule": rule,
        "sources": {names[0]: len(a), names[1]: len(b)},
        "object_types": {
            names[0]: len(grasp_a),
            names[1]: len(grasp_b),
            "common": len(common),
            "total": int(mixed["object_type"].nunique()),
        },
        "common": common,
        "relabelled": [
            {"object_type": o, "from": grasp_b[o], "to": grasp_a[o], "samples": int((b["object_type"] == o).sum())}
            for o in differing
        ],
        "aliases": aliases,
    }
    return mixed, report


def mix_manifests(
    primary: str | Path,
    secondary: str | Path,
    out: str | Path,
    *,
    rule: str = "primary",
    mapping_primary: GraspMapping | str | Path | None = None,
    mapping_secondary: GraspMapping | str | Path | None = None,
    aliases: str | Path | Mapping[str, str] | None = None,
    vocabulary: str = "v1",
    names: tuple[str, str] = ("handsv2", "mds1"),
    force: bool = False,
) -> tuple[Path, dict[str, Any]]:
    """Load two manifests, mix them (:func:`mix_samples`) and write one manifest.

    ``out`` is a CSV or Parquet file; its ``image_path`` column is rewritten
    relative to ``out``'s folder, so the result loads with the generic adapter.
    Writes ``out`` and ``out.mix.json`` (the report) atomically, only after both
    inputs and the result have been validated.
    """
    out = Path(out)
    if out.exists() and not force:
        raise OutputExistsError(f"{out}: exists; pass --force to overwrite")
    if names[0] == names[1]:
        raise InvalidManifestError(f"the two sources need different names; got {names[0]!r} twice")
    a = load_manifest(primary, mapping=mapping_primary, vocabulary=vocabulary)
    b = load_manifest(secondary, mapping=mapping_secondary, vocabulary=vocabulary)
    if isinstance(aliases, (str, Path)):
        aliases = _read_aliases(Path(aliases))
    mixed, report = mix_samples(a, b, rule=rule, aliases=aliases, names=names)
    out.parent.mkdir(parents=True, exist_ok=True)  # relative paths through '..' need it to exist
    base = out.parent.resolve()
    mixed["image_path"] = [os.path.relpath(p, base) for p in mixed["image"]]
    table = mixed.drop(columns=["image"])
    # the mixed table must itself be a valid manifest (one grasp type per object type, …)
    normalise_manifest(table, root=base, vocabulary=vocabulary, source=f"mix → {out}")
    report.update({"primary": str(primary), "secondary": str(secondary)})
    write_table_atomic(out, table)
    write_text_atomic(
        out.with_name(out.name + ".mix.json"), json.dumps(to_jsonable(report), indent=2, sort_keys=True) + "\n"
    )
    return out, report


def _read_aliases(path: Path) -> dict[str, str]:
    """An alias file: YAML/JSON mapping secondary object name → primary object name."""
    if not path.is_file():
        raise InvalidManifestError(f"{path}: alias file not found")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise InvalidManifestError(f"{path}: cannot parse alias file ({exc})") from None
    if not isinstance(data, dict):
        raise InvalidManifestError(f"{path}: expected a mapping secondary object name → primary object name")
    return {str(k): str(v) for k, v in data.items()}
