# spbench leaderboard submission (see submissions/README.md).
# Unknown fields are errors; check with `spbench leaderboard validate`.
format: spbench-submission/2
name: grasp-vit-plus
version: 1.0.0
authors:
- spbench baselines
description: Bundled baseline grasp-vit-plus (spbench pipeline --suite paper)
model:
  parameters: 1992909
  total_parameters: 1992909
  backbone: timm vit_tiny_patch16_224 with depth 4, 128 px, + the paper head (trained end to end)
  pretraining: none
  training_budget: '20 epochs, batch 64, Adam 1e-3 with cosine decay, label smoothing 0.1, 128 px; cpu
    budget: ~2 min per split seed on 2 CPU cores'
  roles:
  - edge
  uses_focus_point: true
  uses_depth: false
  latency_source: measured
licence: MIT
date: 2026-12-24
toolkit_version: 0.1.0
vocabulary: v1
seeds:
  seed0:
    split_hash: 0e6efdb206e6c8e149afbc856715e4a0eacf4cf9e312d146796f7afff968895e
    predictions_sha256: 448ccd3bf6a634c428b04a4eeac160e9723aed41fd4e1b172a3e71a1992abbf3
  seed1:
    split_hash: b857119a4e4647352104d68845c6b3280eb0214f10e98e9c3109deabf6caa110
    predictions_sha256: 68f0438e79ae7ea402e9d9dc4f0aa6f133eae8924d078aa5aab764b1764b6e20
  seed2:
    split_hash: 2fd34e62d23b8aa3702d8c2af318a43f5be21f8b7c39fc633d5acd1b2e33ac10
    predictions_sha256: 8f3b712401ac49df17880c5c6f23c6aff72d81378d2da2e6de13b6f972647ba5
