"""Jobs built on the library API: the main pipeline (data, baselines, scores, leaderboard), the demo
data, and the executors that spread work over processes, Ray or SLURM."""
