# spbench leaderboard submission (see submissions/README.md).
# Unknown fields are errors; check with `spbench leaderboard validate`.
format: spbench-submission/2
name: grasp-clip-plus
version: 1.0.0
authors:
- spbench baselines
description: Bundled baseline grasp-clip-plus (spbench pipeline --suite paper)
model:
  parameters: 2106765
  total_parameters: 2106765
  backbone: open_clip ViT-S-16 vision tower, 4 layers × 192, 64 px, + the paper head (trained end to end)
  pretraining: none
  training_budget: '20 epochs, batch 64, Adam 1e-3 with cosine decay, label smoothing 0.1, 64 px; cpu
    budget, on a CPU at 1 thread: ~1.5 CPU min per split seed'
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
    predictions_sha256: c7c126d304d87efd64ffda852d733bbda4ce7046792100f6050489f7234ebf60
  seed1:
    split_hash: b857119a4e4647352104d68845c6b3280eb0214f10e98e9c3109deabf6caa110
    predictions_sha256: 1945245dbfa1384752d6b3f0010ed29da93525b9194ce14665ed11ab3974529e
  seed2:
    split_hash: 2fd34e62d23b8aa3702d8c2af318a43f5be21f8b7c39fc633d5acd1b2e33ac10
    predictions_sha256: aeefe72dc08deee7f2b7317b35b06030a2b9dd0d75cb5b1406e36f0c2489241b
