"""Leaderboard submissions: strict metadata and folder validation, one concern a module.

A submission is one leaderboard entry: one model, scored on one or more frozen
split seeds.  Its folder (``submissions/<name>/``) holds::

    submission.yaml           metadata (:class:`~spbench.submission.meta.SubmissionMeta`, unknown fields are errors)
    seed0/scores.json         the output of ``spbench score`` / ``spbench evaluate``
    seed0/figures/*.png|svg   optional: reliability diagrams, confusion matrices, ...
    seed0/run.json            optional: the runner's record (versions, machine, seeds)
    seed0/model.json          optional: the model's declared metadata
    seed0/latency.json        optional: measured batch-1 latency
    seed0/predictions.parquet required on a frozen split (re-scored); its SHA-256 is in submission.yaml
    seed1/...

:func:`~spbench.submission.checks.load_submission` reads and checks a folder and returns a
:class:`~spbench.submission.checks.Submission`; every problem is collected into one
:class:`~spbench.errors.InvalidSubmissionError` naming the file and the field.
Checks: the metadata schema; the scores schema version; every split hash is a
frozen split of ``splits/MANIFEST.json`` unless the seed is marked
``custom_split: true``; a frozen split's seed matches its folder name; all
seeds share the dataset, size, dataset version and vocabulary (the metadata's
vocabulary, and for a built-in vocabulary exactly its grasp types); no split
appears twice; the seeds listed in ``submission.yaml`` are exactly the seed
folders, with matching hashes; included predictions match their SHA-256.

The modules: the metadata models and their YAML (:mod:`~spbench.submission.meta`), reading and
checking a folder (:mod:`~spbench.submission.checks`: :func:`~spbench.submission.checks.load_submission`,
``load_submissions``, ``check_submissions``), making one (:mod:`~spbench.submission.make`,
``spbench submit``), re-scoring it (:mod:`~spbench.submission.verify`, with
:mod:`~spbench.submission.rescore_cache`), and reproducing it (:mod:`~spbench.submission.reproduce`,
recorded in :mod:`~spbench.submission.ledger`).
"""
