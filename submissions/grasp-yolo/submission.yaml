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
  training_budget: '6 epochs, batch 16, Adam lr0 1e-3 with cosine decay, 64 px, mosaic off; cpu budget:
    2-9 min per split seed on 2 CPU cores'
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
    predictions_sha256: 12570a0006b673506951f83264cc9c5e20cef56154995b4e71a38e9d9ef59f5e
  seed1:
    split_hash: b857119a4e4647352104d68845c6b3280eb0214f10e98e9c3109deabf6caa110
    predictions_sha256: b0bba5bf43ccf9f9c303ce3885c60405b0579c212949f6346114ab050fa6b2e2
  seed2:
    split_hash: 2fd34e62d23b8aa3702d8c2af318a43f5be21f8b7c39fc633d5acd1b2e33ac10
    predictions_sha256: e679979103cec76799c2ab08abe0d8dd4a8eedf072d909e814dff3059f1c4564
