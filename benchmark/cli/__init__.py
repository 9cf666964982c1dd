"""The ``spbench`` command line.

Subcommands live in their own modules and are imported only when used, so
``spbench --help`` is fast and ``spbench score`` never imports torch.  Each
module exposes a click command (or group) under the attribute named here.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Sequence

import click

from spbench.errors import EXTRA_OF_MODULE, SpbenchError, missing_extra_message
from spbench.version import __version__
from spbench.wording import speaking

#: command name -> "module:attribute" (imported lazily).
COMMANDS: dict[str, str] = {
    "score": "spbench.cli.score:score",
    "demo": "spbench.cli.demo:demo",
    "data": "spbench.cli.data:data",
    "splits": "spbench.cli.splits:splits",
    "models": "spbench.cli.models:models",
    "evaluate": "spbench.cli.evaluate:evaluate",
    "merge": "spbench.cli.evaluate:merge",
    "adapt": "spbench.cli.adapters:datasets_cli",
    "aggregate": "spbench.cli.aggregate:aggregate",
    "compare": "spbench.cli.compare:compare",
    "submit": "spbench.cli.submit:submit",
    "leaderboard": "spbench.cli.submit:leaderboard",
    "seal": "spbench.cli.seal:seal",
    "pipeline": "spbench.cli.pipeline:pipeline",
    "slurm-script": "spbench.cli.slurm:slurm_script",
}


class LazyGroup(click.Group):
    """A click group whose subcommands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(name for name in COMMANDS if self._spec_available(name))

    @staticmethod
    def _spec_available(name: str) -> bool:
        module = COMMANDS[name].split(":")[0]
        return importlib.util.find_spec(module) is not None

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS or not self._spec_available(name):
            return None
        module_name, attr = COMMANDS[name].split(":")
        module = importlib.import_module(module_name)
        command: click.Command = getattr(module, attr)
        return command


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="spbench")
@click.pass_context
def cli(ctx: click.Context) -> None:
    """spbench: score grasp-type predictions for semantic projection.

    Typical use: `spbench score PREDICTIONS --truth TRUTH --out DIR`.
    Run `spbench COMMAND --help` for each command's options.
    """
    # errors name this command's flags (--force, --out), also those raised inside the library API it calls
    ctx.with_resource(speaking("cli"))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: user mistakes become one line per problem and exit code 2."""
    try:
        cli.main(args=argv, prog_name="spbench", standalone_mode=False)
    except SpbenchError as err:
        for line in err.problems:
            click.echo(f"error: {line}", err=True)
        return 2
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        return 130
    except click.ClickException as err:
        err.show()
        return err.exit_code
    except click.exceptions.Exit as err:
        return err.exit_code
    except ModuleNotFoundError as err:
        if (err.name or "").split(".")[0] not in EXTRA_OF_MODULE:
            raise
        click.echo(f"error: {missing_extra_message(err.name or '', 'this command')}", err=True)
        return 2
    return 0


def run() -> None:
    """Console-script wrapper around :func:`main`."""
    sys.exit(main())
