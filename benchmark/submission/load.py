"""Leaderboard submissions: strict metadata and folder validation.

A submission is one leaderboard entry: one model, scored on one or more frozen
split seeds.  Its folder (``submissions/<name>/``) holds::

    submission.yaml           metadata (:class:`SubmissionMeta`, unknown fields are errors)
    seed0/scores.json         the output of ``spbench score`` / ``spbench evaluate``
    seed0/figures/*.png|svg   optional: reliability diagrams, confusion matrices, ...
    seed0/run.json            optional: the runner's record (versions, machine, seeds)
    seed0/model.json          optional: the model's declared metadata
    seed0/latency.json        optional: measured batch-1 latency
    seed0/predictions.parquet required on a frozen split (re-scored); its SHA-256 is in submission.yaml
    seed1/...

:func:`load_submission` reads and checks a folder and returns a
:class:`Submission`; every problem is collected into one
:class:`~spbench.errors.InvalidSubmissionError` naming the file and the field.
Checks: the metadata schema; the scores schema version; every split hash is a
frozen split of ``splits/MANIFEST.json`` unless the seed is marked
``custom_split: true``; a frozen split's seed matches its folder name; all
seeds share the dataset, size, dataset version and vocabulary (the metadata's
vocabulary, and for a built-in vocabulary exactly its grasp types); no split
appears twice; the seeds listed in ``submission.yaml`` are exactly the seed
folders, with matching hashes; included predictions match their SHA-256.

The code lives in three modules, one concern each, all re-exported here (import from
``spbench.submission.load`` as before): :mod:`spbench.submission.meta` (the metadata models
and their YAML), :mod:`spbench.submission.checks` (reading and checking folders) and
:mod:`spbench.submission.make` (``spbench submit``).
"""

from __future__ import annotations

from spbench.io import file_sha256, swap_directory  # noqa: F401 (re-exported)
from spbench.scoring.document import SUPPORTED_SCORES_SCHEMAS, read_scores, scores_problems  # noqa: F401
from spbench.submission.checks import (  # noqa: F401 (re-exported)
    FIGURES_DIR,
    RUN_RECORD_FILES,
    SCORES_FILE,
    Refused,
    SeedScores,
    Submission,
    check_submissions,
    default_jobs,
    frozen_split_hashes,
    load_submission,
    load_submissions,
    scores_split_hash,
    submission_folders,
    submission_problems,
)
from spbench.submission.make import DEFAULT_MAX_PREDICTIONS_MB, RunInput, make_submission, read_run_input, seed_name_of  # noqa: F401 (re-exported)
from spbench.submission.meta import (  # noqa: F401 (re-exported)
    MODEL_BLOCK_FIELDS,
    STATED_MODEL_FIELDS,
    SUBMISSION_FILE,
    SUBMISSION_FORMAT,
    SUBMISSION_FORMAT_V1,
    DeclaredPair,
    SeedRecord,
    SubmissionMeta,
    SubmittedModel,
    meta_problems,
    meta_to_yaml,
    migrate_submission_v1,
    read_yaml_strict,
)
from spbench.tables.predictions import PREDICTIONS_FILE  # noqa: F401 (re-exported: the one name of the file)

#: The public functions and classes (docs/api.md lists these); the constants above are importable too.
__all__ = [
    "SeedRecord",
    "DeclaredPair",
    "SubmittedModel",
    "migrate_submission_v1",
    "SubmissionMeta",
    "SeedScores",
    "Submission",
    "read_yaml_strict",
    "meta_to_yaml",
    "meta_problems",
    "frozen_split_hashes",
    "scores_split_hash",
    "submission_problems",
    "load_submission",
    "submission_folders",
    "default_jobs",
    "load_submissions",
    "check_submissions",
    "Refused",
    "RunInput",
    "read_run_input",
    "seed_name_of",
    "make_submission",
]
