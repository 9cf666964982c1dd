# spbench leaderboard submission (see submissions/README.md).
# Unknown fields are errors; check with `spbench leaderboard validate`.
format: spbench-submission/2
name: grasp-clip
version: 1.0.0
authors:
- spbench baselines
description: Bundled baseline grasp-clip (spbench pipeline --suite paper)
model:
  parameters: 2106765
  total_parameters: 2106765
  backbone: open_clip ViT-S-16 vision tower, 4 layers × 192, 64 px, + the paper head (trained end to end)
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
    predictions_sha256: 19e0da68457d217e7f00fb3c52a179ba1995f5af9afeb70033c28bf8cb02f630
  seed1:
    split_hash: b857119a4e4647352104d68845c6b3280eb0214f10e98e9c3109deabf6caa110
    predictions_sha256: 689bdfc8bd3f232d81ea94c0d2f283ef31d567c756ba57491e86bef9fc65152f
  seed2:
    split_hash: 2fd34e62d23b8aa3702d8c2af318a43f5be21f8b7c39fc633d5acd1b2e33ac10
    predictions_sha256: f12b47f9633dc7fcaf796ac762e1bdbdd5d795e34c74dab7213f364d82c16cc5
