"""Nothing executable crosses from the model process to the runner (issue 21, first part).

The model process's messages are JSON and numpy arrays (spbench.run.wire), read without pickle; a
plugin that writes its own pickle to the results pipe ran code in the runner before.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from spbench.errors import PluginError
from spbench.run import evaluate, wire
from tests.test_runner import samples  # noqa: F401 (the fixture: tiny PNGs and their table)

PLUGINS = Path(__file__).parent / "plugins"


def test_a_frame_round_trips_json_and_arrays():
    message = ("result", 3, {"probs": np.eye(3, dtype=np.float32), "flags": {"no_box": np.array([True, False])}}, 0.5)
    kind, k, payload, seconds = wire.decode(wire.encode(message))
    assert (kind, k, seconds) == ("result", 3, 0.5)
    assert payload["probs"].dtype == np.float32 and np.array_equal(payload["probs"], np.eye(3))
    assert payload["flags"]["no_box"].tolist() == [True, False]
    ids = wire.decode(wire.encode(("x", np.array(["a", "bb"], dtype=object))))[1]
    assert ids.tolist() == ["a", "bb"] and ids.dtype.kind == "U"


@pytest.mark.parametrize(
    "frame",
    [
        b"\x80\x04\x95",  # the start of a pickle
        b"\x05\x00\x00\x00[1, ",  # JSON cut short
        wire.encode(("x",))[:-1] + b"]" + b"\x10\x00\x00\x00",  # an array block that is not there
        b"\x02\x00\x00\x00{}",  # no kind
    ],
)
def test_anything_else_is_refused(frame):
    with pytest.raises(wire.MalformedMessage):
        wire.decode(frame)


def test_an_object_array_is_never_loaded():
    import io
    import struct

    header = b'["result", {"__array__": 0}]'
    block = io.BytesIO()
    np.save(block, np.array([object()], dtype=object), allow_pickle=True)
    frame = struct.pack("<I", len(header)) + header + struct.pack("<I", block.tell()) + block.getvalue()
    with pytest.raises(wire.MalformedMessage, match="not JSON and numpy arrays"):
        wire.decode(frame)


def test_a_pickle_sent_by_a_plugin_runs_nothing_in_the_runner(samples, tmp_path):  # noqa: F811
    marker = tmp_path / "ran"
    with pytest.raises(PluginError, match="not JSON and numpy arrays"):
        evaluate(
            f"{PLUGINS / 'smuggler.py'}:PickleSmuggler",
            samples,
            tmp_path / "run",
            model_kwargs={"marker": str(marker)},
            latency_samples=0,
            progress=False,
        )
    assert not (marker.exists() and marker.read_text() == str(os.getpid())), "the plugin's pickle ran in the runner"


def test_an_oversized_message_is_refused(samples, tmp_path):  # noqa: F811
    with pytest.raises(PluginError, match="more than"):
        evaluate(
            f"{PLUGINS / 'smuggler.py'}:Flooder",
            samples,
            tmp_path / "run",
            batch_size=4,
            latency_samples=0,
            progress=False,
        )
