"""Click options whose default (and, where the field documents itself, help) come from the library.

``from_config(ScoreConfig, "n_resamples", "--bootstrap", "n_resamples", type=int, help=...)`` is a
``click.option`` whose default is ``ScoreConfig.n_resamples``: a config dataclass field, or a keyword
parameter of a library function (``from_config(api.make_submission, "max_predictions_mb", ...)``).
The default is written once, in the library; the option remembers where it came from
(``option.config_field``), which tests/test_cli_defaults.py checks for every option of every command.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

#: The attribute of a click Option that names the (owner, field) its default comes from.
CONFIG_FIELD = "config_field"


def config_default(owner: Any, name: str) -> Any:
    """The default of field ``name`` of the dataclass ``owner``, or of keyword ``name`` of the function ``owner``."""
    if dataclasses.is_dataclass(owner):
        for f in dataclasses.fields(owner):
            if f.name == name:
                if f.default is not dataclasses.MISSING:
                    return f.default
                if f.default_factory is not dataclasses.MISSING:
                    return f.default_factory()
                raise TypeError(f"{getattr(owner, '__name__', owner)}.{name} has no default")
        raise TypeError(f"{getattr(owner, '__name__', owner)} has no field {name!r}")
    parameter = inspect.signature(owner).parameters[name]
    if parameter.default is inspect.Parameter.empty:
        raise TypeError(f"{owner.__qualname__}({name}) has no default")
    return parameter.default


def config_help(owner: Any, name: str) -> str | None:
    """The ``help`` a dataclass field declares in its metadata, if any."""
    if dataclasses.is_dataclass(owner):
        for f in dataclasses.fields(owner):
            if f.name == name:
                return f.metadata.get("help")
    return None


def as_option_text(value: Any) -> Any:
    """A library default as the command line writes it: a tuple as comma-separated text (``0.0`` as ``0``)."""
    if isinstance(value, tuple):
        return ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value)
    return value


def from_config(
    owner: Any,
    name: str,
    *param_decls: str,
    show: Callable[[Any], Any] = as_option_text,
    **attrs: Any,
) -> Callable[[Any], Any]:
    """``click.option(*param_decls, default=<owner's default of name>, show_default=True, **attrs)``.

    ``show``: how the default is written on the command line (default: tuples as comma-separated text).
    ``help`` is the field's ``metadata["help"]`` where it declares one (then passing ``help`` too is an error).
    """
    default = show(config_default(owner, name))
    attrs.setdefault("show_default", default is not None and default is not False)
    declared = config_help(owner, name)
    if declared and "help" in attrs:
        raise TypeError(f"{getattr(owner, '__name__', owner)}.{name} declares its help; do not write it again")
    if declared:
        attrs["help"] = declared
    if isinstance(default, Path):
        attrs.setdefault("type", click.Path(path_type=Path))
    decorator = click.option(*param_decls, default=default, **attrs)

    def apply(f: Any) -> Any:
        f = decorator(f)
        params = f.params if isinstance(f, click.Command) else f.__click_params__
        setattr(params[-1], CONFIG_FIELD, (owner, name))
        return f

    return apply
