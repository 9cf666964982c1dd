# spbench leaderboard submission (see submissions/README.md).
# Unknown fields are errors; check with `spbench leaderboard validate`.
format: spbench-submission/2
name: grasp-yolo
version: 1.0.0
authors:
- spbench baselines
description: Bundled baseline grasp-yolo (spbench pipeline --suite paper)
model:
  parameters: 3013367
  total_parameters: 3013383
  backbone: ultralytics yolov8n
  pretraining: none
  training_budget: '14 epochs, batch 16, Adam lr0 1e-3 with cosine decay, 128 px, mosaic off; cpu budget:
    ~3 min per split seed on 2 CPU cores'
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
    predictions_sha256: 03ee2564d349e9d2dd488c18809b81a156b8c4fa32ae17d7a6a1eb6d4ae2e401
  seed1:
    split_hash: b857119a4e4647352104d68845c6b3280eb0214f10e98e9c3109deabf6caa110
    predictions_sha256: ccce4967dbbe7fb7c9aaae4c9805d75c255b1beae953288fe5a8996a7966bf19
  seed2:
    split_hash: 2fd34e62d23b8aa3702d8c2af318a43f5be21f8b7c39fc633d5acd1b2e33ac10
    predictions_sha256: ef0ce85e0917d73827be7350113eed5488cd353afc41109f6c139ca3b2335e58
