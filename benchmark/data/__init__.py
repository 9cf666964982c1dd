"""Datasets: the embedded GraspSynth generator and its exports.

Importing this package is cheap: pybullet and Pillow are imported only by the
functions that render (``spbench.data.render``, ``spbench.data.graspsynth``).

Contracts others rely on:

- dataset name ``graspsynth-v1``; generator version
  ``spbench.data.graspsynth.GENERATOR_VERSION`` (``"graspsynth-1.0"``);
- sample ids ``f"gs1-{object_type}-{index:04d}"`` (index 0-based per object
  type, independent of the number of worker processes);
- ``spbench.data.catalogue.load_catalogue()`` for the object catalogue.
"""

DATASET_NAME = "graspsynth-v1"

__all__ = ["DATASET_NAME"]
