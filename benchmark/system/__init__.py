"""What every stage uses to run work: worker pools, safe process spawning, memory and device
reports, and latency timing.  Nothing here knows about samples, models or scores."""
