"""`spbench slurm-script`: the array and merge jobs are valid bash, name the right shards, and,
run here as SLURM would run them, give the predictions of an unsharded run."""

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from spbench.cli import main
from spbench.errors import InvalidInputError
from spbench.jobs.slurm import SlurmJob, slurm_scripts

PLUGIN = str(Path(__file__).parent / "plugins" / "valid.py") + ":ValidModel"
EVALUATE = [PLUGIN, "--size", "tiny", "--quiet", "--latency-samples", "2", "--batch-size", "4"]


def test_scripts_are_valid_bash_and_name_every_shard(tmp_path, capsys):
    out = tmp_path / "run"
    assert (
        main(
            [
                "slurm-script",
                *EVALUATE,
                "--out",
                str(out),
                "--shards",
                "4",
                "--gpus-per-shard",
                "1",
                "--partition",
                "gpu",
                "--setup",
                "module load cuda",
                "--merge-option=--bootstrap=50",
            ]
        )
        == 0
    )
    assert "submit.sh" in capsys.readouterr().out
    folder = out / "slurm"
    for name in ("evaluate.sbatch", "merge.sbatch", "submit.sh"):
        check = subprocess.run(["bash", "-n", str(folder / name)], capture_output=True, text=True)
        assert check.returncode == 0, check.stderr
        assert os.access(folder / name, os.X_OK)
    array = (folder / "evaluate.sbatch").read_text()
    assert "#SBATCH --array=0-3" in array and "#SBATCH --gpus-per-task=1" in array
    assert "#SBATCH --partition=gpu" in array and "module load cuda" in array
    assert '--shard "${SLURM_ARRAY_TASK_ID}/${N}"' in array and "N=4" in array
    assert f'--out {out.resolve()}/shards/"${{SLURM_ARRAY_TASK_ID}}"' in array
    merge = (folder / "merge.sbatch").read_text()
    named = re.findall(r"/shards/(\d+)", merge)
    assert named == ["0", "1", "2", "3"] and "--bootstrap=50" in merge
    assert "--gpus-per-task" not in merge
    submit = (folder / "submit.sh").read_text()
    assert "--dependency=afterok:" in submit and "merge.sbatch" in submit


def test_evaluate_options_that_the_scripts_set_are_refused():
    with pytest.raises(InvalidInputError, match="--shard is set by the scripts"):
        SlurmJob(evaluate_args=("m", "--shard", "0/2"), out=Path("o"), shards=2)
    with pytest.raises(InvalidInputError, match="at least 1"):
        SlurmJob(evaluate_args=("m",), out=Path("o"), shards=0)
    assert "--array=0-0" in slurm_scripts(SlurmJob(evaluate_args=("m",), out=Path("o"), shards=1))["evaluate.sbatch"]


@pytest.mark.skipif(
    not all(importlib.util.find_spec(m) for m in ("pybullet", "PIL")),
    reason="rendering GraspSynth needs the data extra",
)
def test_array_tasks_then_merge_equal_an_unsharded_run(tmp_path):
    local = tmp_path / "local"
    assert main(["evaluate", *EVALUATE, "--out", str(local), "--no-score"]) == 0
    out = tmp_path / "run"
    assert (
        main(
            [
                "slurm-script",
                *EVALUATE,
                "--out",
                str(out),
                "--shards",
                "2",
                "--spbench",
                f"{sys.executable} -m spbench",
                "--merge-option=--no-score",
            ]
        )
        == 0
    )
    root = str(Path(__file__).resolve().parent.parent)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    for task in ("1", "0"):  # array tasks run in any order
        done = subprocess.run(
            ["bash", str(out / "slurm" / "evaluate.sbatch")],
            env={**env, "SLURM_ARRAY_TASK_ID": task},
            capture_output=True,
            text=True,
        )
        assert done.returncode == 0, done.stdout + done.stderr
    done = subprocess.run(["bash", str(out / "slurm" / "merge.sbatch")], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert (out / "predictions.parquet").read_bytes() == (local / "predictions.parquet").read_bytes()
