"""The two tables every score is computed from: a model's predictions (:mod:`spbench.tables.predictions`)
and the ground truth of a split (:mod:`spbench.tables.truth`), their file formats and their checks."""
