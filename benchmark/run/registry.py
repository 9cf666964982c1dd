"""Finding and loading model plugins without editing the library.

A model *spec* is one of

- a registered name: bundled (the ``baselines`` package's ``REGISTRY`` dict,
  or :func:`register_builtin`) or installed through the entry-point group
  ``spbench.models`` (``[project.entry-points."spbench.models"]
  my-model = "my_pkg.models:MyModel"`` in the plugin's pyproject);
- ``"module.path:Attr"``: an importable module and a class, factory or instance;
- ``"path/to/file.py:Attr"``: a Python file loaded directly.

Targets are imported only when loaded, so listing models is cheap.  A name
registered twice with different targets, or an object that does not implement
:mod:`spbench.plugin`'s interface, is a :class:`PluginError`.
"""

from __future__ import annotations

import ast
import hashlib
import importlib
import importlib.machinery
import importlib.util
import inspect
import sys
import traceback
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from spbench.errors import PluginError, SpbenchError
from spbench.plugin import check_model

if TYPE_CHECKING:
    from _typeshed.importlib import MetaPathFinderProtocol

ENTRY_POINT_GROUP = "spbench.models"

#: name -> "module:Attr", added by :func:`register_builtin`.
_REGISTERED: dict[str, str] = {}


@dataclass(frozen=True)
class ModelEntry:
    """One registered model: its name, its ``"module:Attr"`` target and where it came from."""

    name: str
    target: str
    source: str  # "bundled", "registered", or "entry point (<distribution>)"


def register_builtin(name: str, target: str) -> None:
    """Register ``name`` -> ``"module:Attr"``; re-registering the same target is a no-op."""
    if ":" not in target:
        raise PluginError(f"register_builtin({name!r}, {target!r}): target must be 'module:Attr'")
    existing = _REGISTERED.get(name)
    if existing is not None and existing != target:
        raise PluginError(
            f"model name {name!r} is already registered as {existing!r}; "
            f"cannot register it again as {target!r}. Choose another name."
        )
    _REGISTERED[name] = target


def _bundled() -> dict[str, str]:
    """The ``baselines`` package's ``REGISTRY`` (name -> "module:Attr"), if it has one."""
    try:
        module = importlib.import_module("spbench.baselines")
    except ImportError:
        return {}
    registry = getattr(module, "REGISTRY", None) or {}
    return {str(k): str(v) for k, v in dict(registry).items()}


def _entry_points() -> list[ModelEntry]:
    entries = []
    for ep in importlib_metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = getattr(ep, "dist", None)
        dist_name = getattr(dist, "name", None) or "unknown distribution"
        entries.append(ModelEntry(ep.name, ep.value, f"entry point ({dist_name})"))
    return entries


def list_models() -> list[ModelEntry]:
    """Every named model (bundled, registered, installed), sorted by name.

    Raises :class:`PluginError` if two sources claim one name for different targets.
    """
    candidates = [ModelEntry(n, t, "bundled") for n, t in _bundled().items()]
    candidates += [ModelEntry(n, t, "registered") for n, t in _REGISTERED.items()]
    candidates += _entry_points()
    by_name: dict[str, ModelEntry] = {}
    problems = []
    for entry in candidates:
        seen = by_name.get(entry.name)
        if seen is None:
            by_name[entry.name] = entry
        elif seen.target != entry.target:
            problems.append(
                f"model name {entry.name!r} is claimed twice: {seen.target!r} ({seen.source}) "
                f"and {entry.target!r} ({entry.source}); uninstall or rename one of them"
            )
    if problems:
        raise PluginError(problems)
    return sorted(by_name.values(), key=lambda e: e.name)


def _split_spec(spec: str) -> tuple[str, str] | None:
    """``"left:Attr"`` -> (left, Attr); None for a bare name.  rsplit keeps 'C:\\x.py' paths whole."""
    if ":" not in spec:
        return None
    left, attr = spec.rsplit(":", 1)
    if not left or not attr.isidentifier():
        raise PluginError(
            f"model spec {spec!r}: expected 'module:Class', 'path/to/file.py:Class' "
            "or a registered name (see `spbench models list`)"
        )
    return left, attr


def is_file_spec(spec: str) -> bool:
    """Whether ``spec`` names a Python file (``path/to/file.py:Attr``)."""
    parts = _split_spec(spec)
    return parts is not None and (parts[0].endswith(".py") or "/" in parts[0] or "\\" in parts[0])


def _short_traceback(source: str, exc: BaseException) -> str:
    frames = traceback.format_exception(type(exc), exc, exc.__traceback__)
    return f"{source}: import failed with {type(exc).__name__}: {exc}\n" + "".join(frames[-6:]).rstrip()


def _import_file(path: Path, spec: str) -> ModuleType:
    if not path.is_file():
        raise PluginError(f"model spec {spec!r}: file {path} not found")
    resolved = path.resolve()
    # A stable, unique module name: the same file is imported once per process, and
    # pickled objects from it can be found again under that name.
    name = (
        "spbench_plugin_"
        + hashlib.sha1(str(resolved).encode()).hexdigest()[:12]
        + "_"
        + "".join(c if c.isalnum() else "_" for c in resolved.stem)
    )
    if name in sys.modules:
        return sys.modules[name]
    module_spec = importlib.util.spec_from_file_location(name, resolved)
    if module_spec is None or module_spec.loader is None:
        raise PluginError(f"model spec {spec!r}: {path} cannot be imported as a Python module")
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[name] = module
    try:
        module_spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise PluginError(_short_traceback(str(path), exc)) from None
    return module


def _import_module(module_name: str, spec: str) -> ModuleType:
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            raise PluginError(
                f"model spec {spec!r}: no module named {module_name!r}; is the plugin "
                "installed (pip install -e .) or on PYTHONPATH?"
            ) from None
        raise PluginError(_short_traceback(module_name, exc)) from None
    except Exception as exc:
        raise PluginError(_short_traceback(module_name, exc)) from None


#: Module paths of spbench before 0.2 (three top-level packages), as recorded in older run folders and
#: submissions, and where they live now.  Removed in 1.0.
OLD_MODULE_PREFIXES = {
    "baselines.": "spbench.baselines.",
    "leaderboard.": "spbench.leaderboard.",
    "benchmark.": "spbench.",
}
_NOTICED: set[str] = set()


def upgrade_spec(spec: str) -> str:
    """``spec`` with a pre-0.2 module path (``baselines.uniform:UniformModel``) rewritten to its home under
    ``spbench``, with a one-line notice on stderr (once per spec); any other spec unchanged."""
    if is_file_spec(spec):
        return spec
    for old, new in OLD_MODULE_PREFIXES.items():
        if spec.startswith(old) and ":" in spec:
            upgraded = new + spec[len(old) :]
            if spec not in _NOTICED:
                _NOTICED.add(spec)
                sys.stderr.write(
                    f"spbench: model spec {spec!r} uses the module path of spbench < 0.2; reading it as "
                    f"{upgraded!r} (write the new path: the old one is removed in 1.0)\n"
                )
            return upgraded
    return spec


def resolve_target(spec: str) -> str:
    """The ``"module:Attr"`` or ``"file.py:Attr"`` target of ``spec`` (a name is looked up)."""
    if _split_spec(spec) is not None:
        return upgrade_spec(spec)
    entries = {e.name: e for e in list_models()}
    if spec not in entries:
        known = ", ".join(entries) or "none"
        raise PluginError(
            f"unknown model {spec!r}; registered models: {known}. Pass 'module:Class' or "
            "'path/to/file.py:Class' for a model that is not registered"
        )
    return entries[spec].target


def load_object(spec: str) -> Any:
    """Import what ``spec`` points to (a class, factory or instance), without instantiating it."""
    target = resolve_target(spec)
    parts = _split_spec(target)
    if parts is None:  # a registry entry whose target is a bare name
        raise PluginError(f"model {spec!r}: its registered target {target!r} is not 'module:Attr' or 'file.py:Attr'")
    left, attr = parts
    module = _import_file(Path(left), spec) if is_file_spec(target) else _import_module(left, spec)
    if not hasattr(module, attr):
        candidates = [
            n
            for n, v in vars(module).items()
            if inspect.isclass(v) and callable(getattr(v, "predict", None)) and v.__module__ == module.__name__
        ]
        hint = f"; classes with predict() there: {', '.join(candidates)}" if candidates else ""
        raise PluginError(f"model spec {spec!r}: {left} has no attribute {attr!r}{hint}")
    return getattr(module, attr)


def load_model(spec: str, **kwargs: Any) -> Any:
    """Load and instantiate the model ``spec`` names, passing ``kwargs`` to its constructor.

    Returns a model whose metadata validated (see :func:`spbench.plugin.check_model`).
    """
    obj = load_object(spec)
    if inspect.isclass(obj) or (callable(obj) and not hasattr(obj, "predict")):
        try:
            model = obj(**kwargs)
        except SpbenchError as err:  # the model's own clear message, e.g. "weights file not found"
            raise PluginError([f"model spec {spec!r}: {p}" for p in err.problems]) from None
        except Exception as exc:
            frames = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)[-6:]).rstrip()
            raise PluginError(
                f"model spec {spec!r}: constructing it failed with {type(exc).__name__}: {exc}\n{frames}"
            ) from None
    else:
        if kwargs:
            raise PluginError(f"model spec {spec!r} names an instance; it takes no options (got {', '.join(kwargs)})")
        model = obj
    check_model(model, source=f"model {spec!r}")
    return model


def _normalise_spec(spec: str) -> str:
    """Make a file spec absolute (the child may run elsewhere, and resume compares it)."""
    parts = _split_spec(spec)
    if parts is not None and is_file_spec(spec):
        left, attr = parts
        return f"{Path(left).resolve()}:{attr}"
    return spec


def check_spec(spec: str) -> None:
    """Raise PluginError unless ``spec`` is well formed and names something that exists: a known name, a
    Python file that exists, or a module that can be found, without running any of it.

    The runner calls this before anything is written; the plugin itself is imported only in the model
    process (:mod:`spbench.run.child`), under the load timeout and inside the sandbox, so an error in
    its code, or its attribute missing, is reported from there.  Nothing here executes plugin code:
    a module is located with :class:`importlib.machinery.PathFinder` (top-level name only, which runs
    no package ``__init__``).
    """
    target = resolve_target(spec)
    parts = _split_spec(target)
    if parts is None:
        raise PluginError(f"model {spec!r}: its registered target {target!r} is not 'module:Attr' or 'file.py:Attr'")
    left, _ = parts
    if is_file_spec(target):
        path = Path(left)
        if not path.is_file():
            raise PluginError(f"model spec {spec!r}: file {path} not found")
        if path.suffix != ".py":
            raise PluginError(f"model spec {spec!r}: {path} is not a Python file (.py)")
        problem = _static_attribute_problem(path, parts[1])
        if problem:
            raise PluginError(f"model spec {spec!r}: {problem}")
        return
    top = left.split(".", 1)[0]
    if top in sys.modules:
        return
    try:
        found = importlib.machinery.PathFinder.find_spec(top) or importlib.util.find_spec(top)
    except (ImportError, ValueError):
        found = None
    if found is None and not any(
        getattr(finder, "find_spec", None) and _safe_find(finder, top) for finder in sys.meta_path
    ):
        raise PluginError(
            f"model spec {spec!r}: no module named {top!r}; is the plugin installed (pip install -e .) "
            "or on PYTHONPATH?"
        )


def _static_attribute_problem(path: Path, attr: str) -> str | None:
    """Whether the file ``path`` plainly lacks a top-level ``attr``: read with :mod:`ast` (parsed, never run).
    None when it defines or imports the name, or could make it in ways a parser cannot follow
    (a module ``__getattr__``, a star import, ``globals()``); a file that does not parse is left to the
    model process, which reports the error with its traceback."""
    try:
        tree = ast.parse(path.read_bytes(), filename=str(path))
    except (SyntaxError, ValueError, OSError):
        return None
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            for alias in node.names:
                if alias.name == "*":
                    return None
                names.add((alias.asname or alias.name).split(".")[0])
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                names.update(n.id for n in ast.walk(target) if isinstance(n, ast.Name))
        elif not isinstance(node, (ast.Expr, ast.Pass)):
            return None  # if / try / with / for at top level: the parser cannot say what they define
    if attr in names or "__getattr__" in names or "globals" in ast.dump(tree):
        return None
    return f"{path} defines no {attr!r} (defined at its top level: {', '.join(sorted(names)) or 'nothing'})"


def _safe_find(finder: MetaPathFinderProtocol, name: str) -> bool:
    try:
        return finder.find_spec(name, None) is not None
    except Exception:
        return False
