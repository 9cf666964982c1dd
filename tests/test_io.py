"""Atomic writes never leave half-written files; outputs are not overwritten silently."""

import json

import numpy as np
import pytest

from spbench.errors import OutputExistsError
from spbench.io import prepare_output_dir, write_json_atomic, write_with


def test_json_nan_becomes_null(tmp_path):
    path = write_json_atomic(tmp_path / "x.json", {"a": float("nan"), "b": np.float32(0.5), "c": np.arange(2)})
    assert json.loads(path.read_text()) == {"a": None, "b": 0.5, "c": [0, 1]}


def test_failed_write_keeps_old_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "fig.png"
    target.write_text("old")

    def broken(tmp):
        tmp.write_text("half")
        raise RuntimeError("crash mid-write")

    with pytest.raises(RuntimeError):
        write_with(target, broken)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]


def test_output_dir_not_overwritten_without_force(tmp_path):
    out = tmp_path / "out"
    prepare_output_dir(out)
    (out / "scores.json").write_text("{}")
    with pytest.raises(OutputExistsError, match="--force"):
        prepare_output_dir(out)
    assert prepare_output_dir(out, force=True) == out
