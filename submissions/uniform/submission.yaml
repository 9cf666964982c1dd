# spbench leaderboard submission (see submissions/README.md).
# Unknown fields are errors; check with `spbench leaderboard validate`.
format: spbench-submission/2
name: uniform
version: 1.0.0
authors:
- spbench baselines
description: Bundled baseline uniform (spbench main job)
model:
  parameters: 0
  total_parameters: 0
  pretraining: none
  training_budget: none (no training)
  roles:
  - edge
  uses_focus_point: false
  uses_depth: false
  latency_source: measured
licence: MIT
date: 2026-12-17
toolkit_version: 0.1.0
vocabulary: v1
seeds:
  seed0:
    split_hash: 0e6efdb206e6c8e149afbc856715e4a0eacf4cf9e312d146796f7afff968895e
    predictions_sha256: 257aa568e265ca8ac83c814f10a15781c76ee51e53c46e288970b458def2aa6a
  seed1:
    split_hash: b857119a4e4647352104d68845c6b3280eb0214f10e98e9c3109deabf6caa110
    predictions_sha256: 356c3899e5dfff1004aeb22f7427c6a70ab5346a23a2eeb3e0d905f90cc7a174
  seed2:
    split_hash: 2fd34e62d23b8aa3702d8c2af318a43f5be21f8b7c39fc633d5acd1b2e33ac10
    predictions_sha256: a9e93bab9dfac72cd403a89e54d4fba4a38bbb98ff975b35582202df833c4dd1
