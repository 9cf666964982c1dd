"""The model process's sandbox: bubblewrap around ``python -m spbench.run.child``, and its limits.

The model process runs plugin code, so the runner starts it inside a sandbox built from the kernel's
own mechanisms through `bubblewrap <https://github.com/containers/bubblewrap>`_ (``bwrap``, the tool
Flatpak uses): :func:`bwrap_command` gives it

- new user, pid, mount, IPC, UTS, cgroup and network namespaces (``--unshare-all``; ``--share-net``
  only with ``--allow-network``), uid/gid 65534 inside, every capability dropped, no further user
  namespace (``--disable-userns``): it cannot ``setns`` into the runner's namespaces, and its
  ``/proc`` shows its own processes only;
- a file system holding only the Python environment and spbench's source folders (read-only),
  the paths the caller names (the plugin, declared weights; read-only), the run's inputs folder
  (read-only, as ``/inputs``) and an empty ``/tmp`` (tmpfs, its size capped) as scratch and home;
- ``--die-with-parent`` and ``--new-session``: when the runner goes, every process inside goes.

:class:`SandboxLimits` caps memory, processes, CPU time, file size and the features per sample;
the child applies the rlimits to itself before it imports the plugin (:func:`apply_limits`).

Where ``bwrap`` is missing or the kernel refuses its namespaces, the run still works, unsandboxed:
:func:`sandbox_status` says why, run.json records ``{"kind": "none", "reason": ...}`` and
:func:`sandboxed` tells a reproducing leaderboard to withhold its reproduced tier.
``SPBENCH_SANDBOX=none`` switches the sandbox off on purpose (recorded the same way).
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
import sys
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import spbench
from spbench.errors import InvalidInputError

#: The environment variable that switches the sandbox off (``none``) or insists on it (``bubblewrap``).
SANDBOX_ENV = "SPBENCH_SANDBOX"
#: The uid and gid the model process has inside its user namespace ("nobody").
SANDBOX_UID = 65534
#: Where the model finds its inputs folder inside the sandbox.
INPUTS_MOUNT = "/inputs"
_GIB = 1 << 30


def _total_memory() -> int:
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 16 * _GIB


@dataclass(frozen=True)
class SandboxLimits:
    """Caps on the model process (0 or None: no cap).

    - ``memory_bytes``: RLIMIT_DATA (heap and private writable mappings; RLIMIT_AS would also count the
      address space CUDA reserves, so a GPU model could not start); default the machine's memory;
    - ``processes``: RLIMIT_NPROC, and the runner stops a model with more processes inside its sandbox;
    - ``cpu_seconds``: RLIMIT_CPU of the model process (all its threads);
    - ``file_bytes``: RLIMIT_FSIZE (largest file it may write) and the size of its ``/tmp``;
    - ``features_per_sample``: the most feature values per sample a batch may return.
    """

    memory_bytes: int | None = None
    processes: int | None = 2048
    cpu_seconds: int | None = 7 * 24 * 3600
    file_bytes: int | None = 4 * _GIB
    features_per_sample: int | None = 16384

    def __post_init__(self) -> None:
        if self.memory_bytes is None:
            object.__setattr__(self, "memory_bytes", _total_memory())
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None and (not isinstance(value, int) or value < 0):
                raise InvalidInputError(f"sandbox limit {f.name}={value!r}: expected a whole number >= 0")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def parse(cls, items: SandboxLimits | dict[str, Any] | Iterable[object] | None) -> SandboxLimits:
        """From ``KEY=VALUE`` texts (``memory=8G``, ``processes=64``, ``cpu=3600``, ``file=1G``,
        ``features=8192``; 0 = no cap) or a dict of field names."""
        if isinstance(items, SandboxLimits):
            return items
        if isinstance(items, dict):
            return cls(**items)
        names = {
            "memory": "memory_bytes",
            "processes": "processes",
            "cpu": "cpu_seconds",
            "file": "file_bytes",
            "features": "features_per_sample",
        }
        values: dict[str, int] = {}
        for item in items or ():
            key, sep, text = str(item).partition("=")
            if not sep or key.strip() not in names:
                raise InvalidInputError(
                    f"--limit {item!r}: expected KEY=VALUE with KEY one of {', '.join(names)} (e.g. memory=8G)"
                )
            values[names[key.strip()]] = _size(text.strip(), item)
        return cls(**values)


#: ``KEY=VALUE,KEY=VALUE`` limits for every run (as ``evaluate(limits=...)``), e.g. ``memory=8G,processes=64``.
LIMITS_ENV = "SPBENCH_LIMITS"


def limits_from_environment() -> list[str]:
    """The ``KEY=VALUE`` items of ``$SPBENCH_LIMITS`` (none: the defaults)."""
    return [item.strip() for item in os.environ.get(LIMITS_ENV, "").split(",") if item.strip()]


def _size(text: str, item: object) -> int:
    units = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
    scale = units.get(text[-1:].upper(), 1)
    digits = text[:-1] if scale != 1 else text
    try:
        value = int(float(digits) * scale)
    except ValueError:
        raise InvalidInputError(f"--limit {item!r}: {text!r} is not a number (a size may end in K, M, G)") from None
    if value < 0:
        raise InvalidInputError(f"--limit {item!r}: expected 0 (no cap) or more")
    return value


def apply_limits(limits: dict[str, Any]) -> dict[str, int]:
    """In the model process, before any plugin code: set the rlimits of ``limits`` (soft = hard, so the
    plugin cannot raise them); what was set."""
    import resource  # lazy: POSIX only

    applied = {}
    for name, key in (
        ("RLIMIT_DATA", "memory_bytes"),
        ("RLIMIT_NPROC", "processes"),
        ("RLIMIT_CPU", "cpu_seconds"),
        ("RLIMIT_FSIZE", "file_bytes"),
    ):
        value = limits.get(key)
        if not value or not hasattr(resource, name):
            continue
        which = getattr(resource, name)
        soft, hard = resource.getrlimit(which)
        value = value if hard == resource.RLIM_INFINITY else min(value, hard)
        try:
            resource.setrlimit(which, (value, value))
            applied[name] = value
        except (ValueError, OSError) as exc:
            applied[name] = f"not set: {exc}"
    return applied


def _bwrap() -> str | None:
    return shutil.which("bwrap")


@functools.lru_cache(maxsize=4)
def _probe(bwrap: str, path_env: str) -> tuple[str, str]:
    """``("bubblewrap", version)`` when a minimal sandbox starts here, else ``("none", reason)``."""
    try:
        version = subprocess.run([bwrap, "--version"], capture_output=True, text=True, timeout=20).stdout.strip()
        probe = subprocess.run(
            [*_base_args(network=False), *_python_binds(), sys.executable, "-c", "pass"],
            capture_output=True,
            text=True,
            timeout=60,
        )
    except (OSError, subprocess.SubprocessError) as exc:
        return "none", f"bubblewrap cannot run here ({type(exc).__name__}: {exc})"
    if probe.returncode != 0:
        last = (probe.stderr.strip().splitlines() or ["no message"])[-1]
        return "none", f"bubblewrap is installed but cannot build its namespaces here ({last})"
    return "bubblewrap", version.replace("bubblewrap ", "") or "unknown"


def sandbox_status() -> dict[str, Any]:
    """What this machine gives the model process: ``{"kind": "bubblewrap", "version": ...}`` or
    ``{"kind": "none", "reason": ...}`` (``SPBENCH_SANDBOX=none`` gives the latter on purpose)."""
    if os.environ.get(SANDBOX_ENV, "").strip().lower() in ("none", "off", "0"):
        return {"kind": "none", "reason": f"switched off ({SANDBOX_ENV}={os.environ[SANDBOX_ENV]})"}
    if not sys.platform.startswith("linux"):
        return {"kind": "none", "reason": f"no bubblewrap sandbox on {sys.platform} (Linux only)"}
    bwrap = _bwrap()
    if bwrap is None:
        return {"kind": "none", "reason": "bubblewrap (bwrap) is not installed: apt-get install bubblewrap"}
    kind, detail = _probe(bwrap, os.environ.get("PATH", ""))
    return {"kind": kind, "version": detail} if kind == "bubblewrap" else {"kind": kind, "reason": detail}


def sandboxed(run: dict[str, Any]) -> bool:
    """Whether a run.json (a dict) records a run whose model process was sandboxed; a reproducing
    leaderboard grants its reproduced tier only then."""
    sandbox = run.get("sandbox") if isinstance(run, dict) else None
    return isinstance(sandbox, dict) and sandbox.get("kind") == "bubblewrap"


def unsandboxed_reason(run: dict[str, Any]) -> str | None:
    """None for a sandboxed run; else one line saying why the run does not count as reproduced."""
    if sandboxed(run):
        return None
    sandbox = run.get("sandbox") if isinstance(run, dict) else None
    why = sandbox.get("reason") if isinstance(sandbox, dict) else "run.json records no sandbox (spbench < 0.2)"
    return f"the model ran unsandboxed ({why}); a reproduction needs the bubblewrap sandbox"


# --------------------------------------------------------------------------------------------- the command


def _base_args(*, network: bool) -> list[str]:
    args = [
        _bwrap() or "bwrap",
        "--unshare-all",
        "--unshare-user",
        "--disable-userns",
        "--uid",
        str(SANDBOX_UID),
        "--gid",
        str(SANDBOX_UID),
        "--cap-drop",
        "ALL",
        "--die-with-parent",
        "--new-session",
        "--proc",
        "/proc",
        "--dev",
        "/dev",
        "--tmpfs",
        "/tmp",
        "--chdir",
        "/tmp",
        "--setenv",
        "HOME",
        "/tmp",
        "--setenv",
        "TMPDIR",
        "/tmp",
        "--unsetenv",
        "PWD",
    ]
    if network:
        args.insert(2, "--share-net")
    for folder in ("/usr", "/bin", "/lib", "/lib64", "/lib32", "/sbin"):
        args += ["--ro-bind-try", folder, folder]
    # /etc/fonts: matplotlib's text in a model's own figures (a training curve) asks fontconfig, which
    # prints "Fontconfig error: Cannot load default config file" on every run without it
    etc = (
        "/etc/ld.so.cache",
        "/etc/ld.so.conf",
        "/etc/ld.so.conf.d",
        "/etc/alternatives",
        "/etc/localtime",
        "/etc/fonts",
    )
    for file in etc:
        args += ["--ro-bind-try", file, file]
    if network:
        for file in ("/etc/resolv.conf", "/etc/hosts", "/etc/ssl", "/etc/nsswitch.conf", "/etc/ca-certificates"):
            args += ["--ro-bind-try", file, file]
    return args


def _python_binds() -> list[str]:
    """Read-only binds of the Python environment: prefixes, the interpreter, the import path's folders
    under them, and spbench's own source folders (not the checkout: no splits, runs or submissions)."""
    places: list[Path] = [
        Path(sys.prefix),
        Path(sys.base_prefix),
        Path(sys.exec_prefix),
        Path(sys.executable).resolve().parent,
    ]
    prefixes = [p.resolve() for p in places]
    for entry in sys.path:
        if not entry:
            continue
        path = Path(entry).resolve()
        if any(path == p or p in path.parents for p in prefixes):
            places.append(path)
    package = Path(spbench.__file__).resolve().parent
    places.append(package)
    editable = sys.modules.get("_spbench_editable")
    if editable is not None:  # the editable install: its finder file and the folders it maps
        places.append(Path(str(editable.__file__)).resolve().parent)
        mapped = getattr(editable, "PACKAGES", {})
        places += [Path(p).resolve() for name, p in mapped.items() if name != "spbench.leaderboard"]
    return _binds(places)


def _binds(paths: Iterable[str | Path], flag: str = "--ro-bind") -> list[str]:
    args: list[str] = []
    seen: set[str] = set()
    for path in paths:
        text = str(Path(path).resolve())
        if text in seen or not os.path.exists(text):
            continue
        seen.add(text)
        args += [flag, text, text]
    return args


def _gpu_binds() -> list[str]:
    devices = sorted(str(p) for p in Path("/dev").glob("nvidia*")) + ["/dev/dri"]
    args: list[str] = []
    for device in devices:
        args += ["--dev-bind-try", device, device]
    if any(Path(d).exists() for d in devices[:-1]):
        args += ["--ro-bind-try", "/sys", "/sys", "--ro-bind-try", "/proc/driver/nvidia", "/proc/driver/nvidia"]
    return args


def bwrap_command(
    argv: list[str],
    *,
    read_only: Sequence[Path] = (),
    writable: Sequence[Path] = (),
    inputs: Path | None = None,
    network: bool = False,
    limits: SandboxLimits | None = None,
) -> list[str]:
    """The ``bwrap`` command line that runs ``argv`` (a ``python -m spbench.run.child ...``) sandboxed."""
    args = _base_args(network=network)
    if limits is not None and limits.file_bytes:  # --size must come right before the --tmpfs it sizes
        at = args.index("--tmpfs")
        args[at:at] = ["--size", str(limits.file_bytes)]
    args += _python_binds() + _gpu_binds() + _binds(read_only)
    args += _binds(writable, "--bind")
    if inputs is not None:
        args += ["--ro-bind", str(Path(inputs).resolve()), INPUTS_MOUNT]
    return [*args, "--", *argv]
