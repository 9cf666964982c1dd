# spbench leaderboard submission (see submissions/README.md).
# Unknown fields are errors; check with `spbench leaderboard validate`.
format: spbench-submission/2
name: colour-histogram
version: 1.0.0
authors:
- spbench baselines
description: Bundled baseline colour-histogram (spbench main job)
model:
  parameters: 637
  total_parameters: 637
  backbone: colour histograms of the focus window (the whole image for a dataset without gaze) (no network)
  pretraining: none
  training_budget: 'fitted: standardised logistic regression (C 1) on 16-bin RGB histograms of the focus
    window (the whole image for a dataset without gaze) of the seen train split; seconds on 2 CPU cores'
  roles:
  - edge
  uses_focus_point: true
  uses_depth: false
  latency_source: measured
licence: MIT
date: 2026-12-17
toolkit_version: 0.1.0
vocabulary: v1
seeds:
  seed0:
    split_hash: 0e6efdb206e6c8e149afbc856715e4a0eacf4cf9e312d146796f7afff968895e
    predictions_sha256: dd8beb357f72cee9f31a7bf6adbc6771b48da32965a23e1e0ae3379014d0c0b6
  seed1:
    split_hash: b857119a4e4647352104d68845c6b3280eb0214f10e98e9c3109deabf6caa110
    predictions_sha256: 431be36e9bf7e7e8b9343bdefb885b6a853a6257ff39538a7ffc3cd2b9045190
  seed2:
    split_hash: 2fd34e62d23b8aa3702d8c2af318a43f5be21f8b7c39fc633d5acd1b2e33ac10
    predictions_sha256: d104b7e787baea4a0210e933be6385044d850756e1f0cb770e6d78f32e54fd50
