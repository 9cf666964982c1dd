"""Leaderboard submissions, one concern a module: the metadata (:mod:`~spbench.submission.meta`),
reading and checking a folder (:mod:`~spbench.submission.checks`, :mod:`~spbench.submission.load`),
making one (:mod:`~spbench.submission.make`), re-scoring it (:mod:`~spbench.submission.verify`, with
:mod:`~spbench.submission.rescore_cache`), and reproducing it (:mod:`~spbench.submission.reproduce`,
recorded in :mod:`~spbench.submission.ledger`)."""
