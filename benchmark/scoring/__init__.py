"""One model's scores: the metrics (:mod:`~spbench.scoring.metrics`), their intervals
(:mod:`~spbench.scoring.stats`), the calibrators (:mod:`~spbench.scoring.calibration`), the scores.json
document (:mod:`~spbench.scoring.document`), scoring a predictions file (:mod:`~spbench.scoring.score`),
its report and figures, and the tolerances a re-score is compared within."""
