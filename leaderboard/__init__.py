"""The leaderboard: its tables (:mod:`~spbench.leaderboard.tables`, the values and ranks of
:mod:`~spbench.leaderboard.values` and :mod:`~spbench.leaderboard.ranking`), the paired comparisons
(:mod:`~spbench.leaderboard.paired`), the HGN pairs of entries (:mod:`~spbench.leaderboard.pairs`) and the
static site (:mod:`~spbench.leaderboard.build`, :mod:`~spbench.leaderboard.plots`)."""
