"""The command line only parses and prints (issue 22).

- Every option default comes from the library: a config dataclass field or a library function's
  keyword (``spbench.cli.options.from_config``), so each default is written once.  The test walks
  every option of every command; one with a default and no library field it maps to fails, and so
  does a literal ``default=`` in a command module.
- No command module imports the stages behind the API (``spbench.run``, ``spbench.scoring``,
  ``spbench.hgn``, ``spbench.submission``, ``spbench.leaderboard``): it calls :mod:`spbench.api`
  (or a job of :mod:`spbench.jobs`), at the top of the module or inside a function.

Modules owned by work still in progress are listed in the ``PENDING_*`` sets; each entry must
still be needed (the test fails once it is not), so the lists only shrink.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
from pathlib import Path

import click
import pytest

from spbench.cli import COMMANDS
from spbench.cli.options import CONFIG_FIELD, as_option_text, config_default

ROOT = Path(__file__).resolve().parents[1]
CLI = ROOT / "benchmark" / "cli"

#: The stages a command reaches only through spbench.api.
STAGES = ("spbench.run", "spbench.scoring", "spbench.hgn", "spbench.submission", "spbench.leaderboard")

#: (command module, stage module it still imports): work in progress elsewhere.
PENDING_IMPORTS: set[tuple[str, str]] = set()
PENDING_DEFAULTS: set[tuple[str, str, str]] = set()


def _commands():
    """(path, click command) of every command and subcommand."""
    found = []

    def walk(command, path):
        found.append((path, command))
        if isinstance(command, click.Group):
            for name, sub in command.commands.items():
                walk(sub, (*path, name))

    for name, target in sorted(COMMANDS.items()):
        module, attr = target.split(":")
        try:
            command = getattr(importlib.import_module(module), attr)
        except ModuleNotFoundError as exc:  # a command module not written yet
            pytest.skip(f"{module}: {exc}")
        walk(command, (name,))
    return found


def _options():
    return [
        (path, param)
        for path, command in _commands()
        for param in command.params
        if isinstance(param, click.Option) and param.name != "help"
    ]


def _has_default(param: click.Option) -> bool:
    default = param.default
    if default is None or repr(default) == "Sentinel.UNSET" or (param.multiple and not default):
        return False
    return not (param.is_flag and not param.secondary_opts and default is False)


def _as_field_value(text, field_default):
    """The option's default read back as the library value (comma-separated text -> tuple)."""
    if isinstance(field_default, tuple) and isinstance(text, str):
        kind = type(field_default[0]) if field_default else str
        return tuple(kind(v.strip()) for v in text.split(","))
    if isinstance(field_default, Path):
        return Path(text)
    return text


def test_every_option_default_comes_from_a_library_field():
    missing, wrong, still_pending = [], [], set(PENDING_DEFAULTS)
    for path, param in _options():
        key = (*path, param.opts[0])
        if not _has_default(param):
            continue
        source = getattr(param, CONFIG_FIELD, None)
        if source is None:
            if key in PENDING_DEFAULTS:
                still_pending.discard(key)
                continue
            missing.append(f"spbench {' '.join(path)} {param.opts[0]} (default {param.default!r})")
            continue
        owner, name = source
        expected = config_default(owner, name)
        if _as_field_value(param.default, expected) != expected:
            wrong.append(f"spbench {' '.join(path)} {param.opts[0]}: {param.default!r} vs {owner.__name__}.{name}")
    assert not missing, "defaults written in the command, not taken from a config field:\n" + "\n".join(missing)
    assert not wrong, "option defaults that differ from their config field:\n" + "\n".join(wrong)
    assert not still_pending, f"no longer pending, remove from PENDING_DEFAULTS: {sorted(still_pending)}"


def test_the_option_defaults_follow_their_field():
    """A changed config default changes the command's default: it is read, not copied."""
    from spbench.cli.options import from_config

    @dataclasses.dataclass(frozen=True)
    class Toy:
        resamples: int = 7
        sides: tuple[str, ...] = ("val", "test")
        penalties: tuple[float, ...] = (0.0, 1.5)

    @click.command()
    @from_config(Toy, "resamples", "--bootstrap", type=int)
    @from_config(Toy, "sides", "--splits")
    @from_config(Toy, "penalties", "--penalties")
    def cmd(bootstrap, splits, penalties):
        """A toy command."""

    defaults = {p.name: p.default for p in cmd.params}
    assert defaults == {"bootstrap": 7, "splits": "val,test", "penalties": "0,1.5"}
    assert {getattr(p, CONFIG_FIELD) for p in cmd.params} == {(Toy, "resamples"), (Toy, "sides"), (Toy, "penalties")}
    assert as_option_text((0.0, 1.0, 5.0)) == "0,1,5"


def test_help_a_field_declares_is_the_options_help_and_written_once():
    from spbench.cli.options import config_help, from_config
    from spbench.config import RunConfig

    declared = 0
    for path, param in _options():
        source = getattr(param, CONFIG_FIELD, None)
        if source is not None and config_help(*source):
            declared += 1
            assert param.help == config_help(*source), f"spbench {' '.join(path)} {param.opts[0]}"
    assert declared >= 10  # RunConfig's, HgnConfig's and ShardConfig's fields document themselves
    with pytest.raises(TypeError, match="declares its help"):
        from_config(RunConfig, "batch_size", "--batch-size", help="Samples per call.")


def _literal_defaults(path: Path) -> list[str]:
    """``default=<literal or expression>`` (other than None / False, or a name) in a call of ``path``."""
    hits = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not isinstance(node, ast.Call):
            continue
        for keyword in node.keywords:
            if keyword.arg != "default":
                continue
            value = keyword.value
            if isinstance(value, ast.Constant) and value.value in (None, False):
                continue
            if isinstance(value, ast.Name | ast.Attribute):  # a value read from elsewhere (from_config's own)
                continue
            hits.append(f"{path.relative_to(ROOT)}:{node.lineno}: default={ast.unparse(value)}")
    return hits


def test_no_default_is_written_in_a_command_module():
    hits = [h for path in sorted(CLI.glob("*.py")) for h in _literal_defaults(path)]
    pending = {"benchmark/cli/models.py", "benchmark/cli/submit.py"}  # see PENDING_DEFAULTS
    found_pending = [h for h in hits if h.split(":")[0] in pending]
    hits = [h for h in hits if h.split(":")[0] not in pending]
    assert not hits, "write the default once, in a config field (spbench.cli.options.from_config):\n" + "\n".join(hits)
    assert len(found_pending) <= len(PENDING_DEFAULTS), found_pending


def test_the_literal_default_check_finds_one():
    sample = CLI.parent.parent / "tests" / "_literal_default_probe.py"
    sample.write_text('import click\n\n@click.option("--bootstrap", default=1000)\ndef f(bootstrap): ...\n')
    try:
        assert _literal_defaults(sample) == ["tests/_literal_default_probe.py:3: default=1000"]
    finally:
        sample.unlink()


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports, at the top or inside a function (``from spbench import run``: spbench.run)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            if node.module == "spbench":
                found |= {f"spbench.{alias.name}" for alias in node.names}
    return found


def _stage_imports() -> set[tuple[str, str]]:
    """(command module, stage module) for every import of a stage by a command module."""
    pairs = set()
    for path in sorted(CLI.glob("*.py")):
        module = "spbench.cli" if path.stem == "__init__" else f"spbench.cli.{path.stem}"
        for name in _imports(path):
            if any(name == s or name.startswith(s + ".") for s in STAGES):
                pairs.add((module, name))
    return pairs


def test_no_command_module_imports_a_stage_behind_the_api():
    pairs = _stage_imports()
    offending = sorted(p for p in pairs if p not in PENDING_IMPORTS)
    assert not offending, "call spbench.api (or spbench.jobs) instead:\n" + "\n".join(f"{m}: {n}" for m, n in offending)
    gone = sorted(p for p in PENDING_IMPORTS if p not in pairs and (CLI / f"{p[0].split('.')[-1]}.py").is_file())
    assert not gone, f"no longer imported, remove from PENDING_IMPORTS: {gone}"


def test_the_import_check_sees_an_import_inside_a_function(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from spbench.scoring.metrics import ece\n")
    assert "spbench.scoring.metrics" in _imports(probe)
