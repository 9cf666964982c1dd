"""Adapters that bring real datasets into spbench's samples table.

Every adapter ends in the same normalised table (see
:mod:`spbench.data.adapters.manifest`): one row per image with
``sample_id, image, image_path, object_type, grasp_type, gaze_x, gaze_y``
(grasp ids of a vocabulary, gaze normalised to [0, 1]²), validated at the
boundary so a bad row is reported, never guessed.

- :mod:`~spbench.data.adapters.manifest`: any dataset described by a CSV or
  Parquet manifest (or an image folder with a metadata table), plus a mapping
  file from the dataset's grasp names to Feix numbers.  HANDSv2 comes in this way.
- :mod:`~spbench.data.adapters.mds1`: MeganePro MDS-1 (per-subject MATLAB
  files plus scene-camera videos) → sampled frames and a manifest.
- :mod:`~spbench.data.adapters.combine`: the paper's §4.1 mix of two manifests.
"""

from spbench.data.adapters.manifest import (
    GraspMapping,
    InvalidManifestError,
    ManifestTable,
    load_grasp_mapping,
    load_manifest,
    load_manifest_table,
    normalise_manifest,
    normalise_manifest_table,
)

__all__ = [
    "GraspMapping",
    "InvalidManifestError",
    "ManifestTable",
    "load_grasp_mapping",
    "load_manifest",
    "load_manifest_table",
    "normalise_manifest",
    "normalise_manifest_table",
]
