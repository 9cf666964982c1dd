"""Python wording for the API's errors, the command's flags for the CLI (issue 23; :mod:`spbench.wording`).

Found by a user: re-running a README cell failed with "pass --force ... choose another --out", the
wording of the command line, while the Python keyword is ``overwrite=True``.  The same error class now
names the keywords inside an API call and the flags inside ``spbench``; ``force=`` still works on the
API as a deprecated alias of ``overwrite=``.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

import spbench as sp
from spbench import wording
from spbench.cli import main
from spbench.errors import OutputExistsError, PluginTimeoutError
from spbench.io import prepare_output_dir
from spbench.jobs.demo import write_demo_inputs

CONFIG = sp.ScoreConfig(n_resamples=20, calibrators=("temperature",))
HOSTILE = Path(__file__).parent / "plugins" / "hostile.py"


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return write_demo_inputs(tmp_path_factory.mktemp("demo") / "demo")


def test_a_notebook_cell_run_twice_is_told_the_keyword(demo, tmp_path):
    out = tmp_path / "scores"
    sp.score_files(demo.edge, truth=demo.truth, config=CONFIG, out=out, figures=False)
    with pytest.raises(OutputExistsError) as err:
        sp.score_files(demo.edge, truth=demo.truth, config=CONFIG, out=out, figures=False)
    message = str(err.value)
    assert "pass overwrite=True" in message and "choose another out" in message and "--" not in message
    again = sp.score_files(demo.edge, truth=demo.truth, config=CONFIG, out=out, figures=False, overwrite=True)
    assert again.out == out


def test_write_demo_inputs_run_twice_is_told_the_keyword(tmp_path):
    write_demo_inputs(tmp_path / "demo")
    with pytest.raises(OutputExistsError, match="pass overwrite=True"):
        write_demo_inputs(tmp_path / "demo")
    assert write_demo_inputs(tmp_path / "demo", overwrite=True).folder.is_dir()


def test_the_command_keeps_its_flags(demo, tmp_path, capsys):
    args = ["score", str(demo.edge), "--truth", str(demo.truth), "--out", str(tmp_path / "s"), "--bootstrap", "20"]
    assert main([*args, "--no-figures"]) == 0
    capsys.readouterr()
    assert main([*args, "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "pass --force" in err and "choose another --out" in err and "overwrite=True" not in err
    # the command's wording ended with the command: the API in the same process speaks Python again
    with pytest.raises(OutputExistsError, match="overwrite=True"):
        sp.score_files(demo.edge, truth=demo.truth, config=CONFIG, out=tmp_path / "s", figures=False)


def test_a_building_block_called_directly_keeps_its_own_keyword_s_flag_wording(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "file").write_text("")
    with pytest.raises(OutputExistsError, match="pass --force"):
        prepare_output_dir(tmp_path / "x")  # its keyword is force, not overwrite


def test_evaluate_into_a_folder_of_other_settings(tmp_path):
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SPBENCH_CACHE", str(tmp_path / "cache"))
        run = sp.evaluate("uniform", dataset="graspsynth-v1", size="tiny", out=tmp_path / "run", score=None)
        with pytest.raises(OutputExistsError) as err:
            sp.evaluate(
                "uniform",
                dataset="graspsynth-v1",
                size="tiny",
                out=tmp_path / "run",
                score=None,
                config=sp.RunConfig(batch_size=7),
            )
        assert "pass overwrite=True to start over, or choose another out" in str(err.value)
        again = sp.evaluate(
            "uniform",
            dataset="graspsynth-v1",
            size="tiny",
            out=tmp_path / "run",
            score=None,
            config=sp.RunConfig(batch_size=7),
            overwrite=True,
        )
    assert again.run.n_samples == run.run.n_samples


def test_the_time_limits_are_named_as_run_config_fields(tmp_path):
    spec = f"{HOSTILE}:SleepyFitModel"
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SPBENCH_CACHE", str(tmp_path / "cache"))
        with pytest.raises(PluginTimeoutError, match=r"raise RunConfig\(fit_timeout=\.\.\.\) if it is just slow"):
            sp.evaluate(
                spec,
                dataset="graspsynth-v1",
                size="tiny",
                out=tmp_path / "run",
                score=None,
                config=sp.RunConfig(fit_timeout=1.5, latency_samples=0, progress=False),
            )


def test_build_leaderboard_refuses_a_foreign_folder_in_python_words(tmp_path):
    (tmp_path / "site").mkdir()
    (tmp_path / "site" / "notes.txt").write_text("mine")
    with pytest.raises(OutputExistsError, match="pass overwrite=True to replace an earlier site"):
        sp.build_leaderboard("submissions", tmp_path / "site")
    with pytest.raises(OutputExistsError, match="even with overwrite=True"):
        sp.build_leaderboard("submissions", tmp_path / "site", sp.LeaderboardConfig(overwrite=True))


def test_force_is_a_deprecated_alias_of_overwrite(demo, tmp_path):
    out = tmp_path / "scores"
    sp.score_files(demo.edge, truth=demo.truth, config=CONFIG, out=out, figures=False)
    with pytest.warns(DeprecationWarning, match=r"score_files\(force=\.\.\.\) is deprecated; use overwrite") as caught:
        sp.score_files(demo.edge, truth=demo.truth, config=CONFIG, out=out, figures=False, force=True)
    assert caught[0].filename == __file__  # the warning points at the caller's line
    with pytest.warns(DeprecationWarning, match="write_demo_inputs"):
        write_demo_inputs(tmp_path / "demo", force=True)
    with pytest.warns(DeprecationWarning, match="LeaderboardConfig"):
        config = sp.LeaderboardConfig(force=True)
    assert config.overwrite is True
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new keyword warns about nothing
        sp.score_files(demo.edge, truth=demo.truth, config=CONFIG, out=out, figures=False, overwrite=True)
        assert sp.LeaderboardConfig(overwrite=True).overwrite


def test_the_outermost_front_door_chooses_the_words():
    assert wording.audience() == "cli" and wording.option("force") == "--force"
    with wording.speaking("python"):
        assert wording.option("force") == "overwrite=True" and wording.option("out") == "out"
        with wording.speaking("cli"):  # an inner call does not change the caller's words
            assert wording.option("force") == "overwrite=True"
    with wording.speaking("cli"), wording.speaking("python"):
        assert wording.option("force") == "--force"
    assert wording.audience() == "cli"
    with pytest.raises(ValueError), wording.speaking("shell"):  # type: ignore[arg-type]
        pass
