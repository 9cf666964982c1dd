# spbench leaderboard submission (see submissions/README.md).
# Unknown fields are errors; check with `spbench leaderboard validate`.
format: spbench-submission/2
name: grasp-vit
version: 1.0.0
authors:
- spbench baselines
description: Bundled baseline grasp-vit (spbench pipeline --suite paper)
model:
  parameters: 1983693
  total_parameters: 1983693
  backbone: timm vit_tiny_patch16_224 with depth 4, 64 px, + the paper head (trained end to end)
  pretraining: none
  training_budget: '20 epochs, batch 64, Adam 1e-3 with cosine decay, label smoothing 0.1, 64 px; cpu
    budget, on a CPU at 1 thread: ~1.5 CPU min per split seed'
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
    predictions_sha256: be83fd79ef5a2056dc3cfd67fc3c027c7539eb0ceba123c9a631278984a9a08f
  seed1:
    split_hash: b857119a4e4647352104d68845c6b3280eb0214f10e98e9c3109deabf6caa110
    predictions_sha256: f49d2812d3c9d586f292984f2fb6148c20adc1da216e170aca804114763fbef4
  seed2:
    split_hash: 2fd34e62d23b8aa3702d8c2af318a43f5be21f8b7c39fc633d5acd1b2e33ac10
    predictions_sha256: c843396bddc6e47b164b29965f938b0c865dc5033935d133abc821c87732b957
