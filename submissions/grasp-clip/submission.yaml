# spbench leaderboard submission (see submissions/README.md).
# Unknown fields are errors; check with `spbench leaderboard validate`.
format: spbench-submission/2
name: grasp-clip
version: 1.0.0
authors:
- spbench baselines
description: Bundled baseline grasp-clip (spbench pipeline --suite paper)
model:
  parameters: 2115981
  total_parameters: 2115981
  backbone: open_clip ViT-S-16 vision tower, 4 layers × 192, 128 px, + the paper head (trained end to end)
  pretraining: none
  training_budget: '20 epochs, batch 64, Adam 1e-3 with cosine decay, label smoothing 0.1, 128 px; cpu
    budget: ~2 min per split seed on 2 CPU cores'
  roles:
  - edge
  uses_focus_point: false
  uses_depth: false
  latency_source: measured
licence: MIT
date: 2026-12-24
toolkit_version: 0.1.0
vocabulary: v1
seeds:
  seed0:
    split_hash: 0e6efdb206e6c8e149afbc856715e4a0eacf4cf9e312d146796f7afff968895e
    predictions_sha256: 74dfa9770ff43f4385c65a7347870000a1ff9dbc8b9f9938f5eb9592d6b74597
  seed1:
    split_hash: b857119a4e4647352104d68845c6b3280eb0214f10e98e9c3109deabf6caa110
    predictions_sha256: dfb8fa80039e75c1ca156eb27b2885839ad56121224b64840d71914d4ade74ef
  seed2:
    split_hash: 2fd34e62d23b8aa3702d8c2af318a43f5be21f8b7c39fc633d5acd1b2e33ac10
    predictions_sha256: 493c02a988e4aa83844d5de2f4e11e3ee1ff599a4023bc2322078529dfc6d588
