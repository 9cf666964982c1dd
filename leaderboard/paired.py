"""Paired bootstrap replicates of the leaderboard entries of one table (docs/protocol.md §8, v1.1).

Entry A ranks above B only when the paired bootstrap interval of A − B lies
above 0: both are resampled with the *same* object types (groups where the
truth has them) per split seed, and the per-seed replicate accuracies are
averaged over the table's seeds before the difference is taken.  This module
does the I/O (predictions of the submissions, truth from the frozen splits)
and hands :func:`spbench.leaderboard.tables.build_tables` one ``(R, E)`` array per
table; the ranking itself (:func:`spbench.leaderboard.ranking.paired_ranks`) is
pure.  Entries without published predictions (or on a custom split whose
truth is not published: ``spbench submit --publish-truth``) make the table fall back to disjoint
intervals, labelled as such.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from spbench.data.datasets import truth_table
from spbench.scoring import metrics, stats
from spbench.submission.checks import SeedScores, Submission, seed_vocabulary
from spbench.submission.verify import rescored_result
from spbench.tables.predictions import PREDICTIONS_FILE, read_predictions
from spbench.tables.truth import read_truth
from spbench.vocabulary import Vocabulary, load_vocabulary

#: Seed of the paired bootstrap (the protocol's default; its resamples: stats.DEFAULT_N_RESAMPLES).
SEED = 0

#: split hash -> (sample ids, labels, clusters, vocabulary) of its unseen test split.
_TestTruth = tuple[np.ndarray, np.ndarray, np.ndarray, Vocabulary]
_TRUTH: dict[str, _TestTruth] = {}


def _test_truth(seed: SeedScores) -> _TestTruth:
    """(sample ids, labels, clusters) of the unseen test split of a frozen-split seed, or of a custom split
    whose truth the submission publishes (checked on loading against its scores), cached by split hash."""
    if seed.frozen_split is None and seed.truth_file is not None:
        key = f"{seed.split_hash}/{seed.scores.get('truth_hash')}"  # a custom split: keyed by its truth too
        if key in _TRUTH:
            return _TRUTH[key]
        custom_vocab = seed_vocabulary(seed.scores, seed.records)
        assert custom_vocab is not None  # validation refused a published truth it could not read
        truth = read_truth(seed.truth_file, custom_vocab)
        test = truth.mask("test")
        order = np.argsort(truth.sample_ids[test], kind="stable")
        clusters = truth.groups if truth.groups is not None else truth.object_type
        _TRUTH[key] = (
            truth.sample_ids[test][order].astype(str),
            truth.labels[test][order],
            np.asarray(clusters[test][order]).astype(str),
            custom_vocab,
        )
        return _TRUTH[key]
    if seed.split_hash not in _TRUTH:
        split = seed.split
        frame = truth_table(split["dataset"], split["split"], size=split["size"])
        test = frame[frame["split"] == "test"].sort_values("sample_id", kind="stable")
        vocab = load_vocabulary(seed.scores["vocabulary"]["name"])
        unit = "group" if "group" in test.columns else "object_type"
        _TRUTH[seed.split_hash] = (
            test["sample_id"].astype(str).to_numpy(),
            vocab.encode(test["grasp_type"]),
            test[unit].astype(str).to_numpy(),
            vocab,
        )
    return _TRUTH[seed.split_hash]


def _has_truth(seed: SeedScores) -> bool:
    """A frozen split's truth is public; a custom split's only where the submission publishes it."""
    return seed.frozen_split is not None or seed.truth_file is not None


def _correct(
    submission: Submission, seed: SeedScores, ids: np.ndarray, labels: np.ndarray, vocab: Vocabulary
) -> np.ndarray:
    result = rescored_result(seed.predictions_sha256) if seed.predictions_sha256 else None
    # the predictions this process re-scored from the same bytes (validation re-scores every entry first)
    preds = (
        result.predictions
        if result is not None
        else read_predictions(submission.path / seed.name / PREDICTIONS_FILE, vocab)
    )
    position = {sid: i for i, sid in enumerate(preds.sample_ids.tolist())}
    rows = np.fromiter((position[s] for s in ids), dtype=np.int64, count=len(ids))
    correct: np.ndarray = (metrics.predict(preds.probs[rows]) == labels).astype(np.float64)
    return correct


def sp_replicates(
    members: Sequence[tuple[Submission, Sequence[SeedScores]]],
    *,
    n_resamples: int = stats.DEFAULT_N_RESAMPLES,
    seed: int = SEED,
) -> np.ndarray | None:
    """``(R, E)`` SP-accuracy replicates, mean over the seeds, for the E ``(submission, seeds)`` members.

    None when any member lacks predictions or a frozen split (then no paired
    ranking is possible).  The same draws serve every entry of a seed.
    """
    if not members:
        return None
    n_seeds = len(members[0][1])
    for _sub, seeds in members:
        if len(seeds) != n_seeds or any(not s.predictions_included or not _has_truth(s) for s in seeds):
            return None
    # a custom split's entries are paired on one published truth: the one every member was scored on
    for k in range(n_seeds):
        first = members[0][1][k]
        if first.frozen_split is None and any(
            s[k].scores.get("truth_hash") != first.scores.get("truth_hash") for _sub, s in members
        ):
            return None
    total: np.ndarray | None = None
    for k in range(n_seeds):
        ids, labels, clusters, vocab = _test_truth(members[0][1][k])
        plan = stats.make_plan(len(ids), clusters=clusters, n_resamples=n_resamples, seed=seed)
        correct = np.column_stack([_correct(sub, seeds[k], ids, labels, vocab) for sub, seeds in members])
        counts = plan.resample_sums(np.ones(len(ids)))
        acc = plan.resample_sums(correct) / counts[:, None]
        total = acc if total is None else total + acc
    return None if total is None else total / n_seeds
