"""The parent's handle on the model process (:class:`ModelProcess`).

Starting it (``python -m spbench.run``, in the sandbox of :mod:`spbench.run.sandbox` where the
machine has one) without the parent's argv and with a reduced environment
(:data:`CHILD_ENV_KEEP`, :func:`child_environment`), receiving its messages
within a timeout (:class:`~spbench.errors.PluginTimeoutError`, or
:class:`~spbench.errors.PluginCrashError` when it dies), and killing it with
every process it started (:func:`descendants`).  The child's side is
:mod:`spbench.run.child`.
"""

from __future__ import annotations

import importlib.machinery
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Mapping
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spbench.errors import PluginCrashError, PluginError, PluginTimeoutError
from spbench.run import wire
from spbench.run.registry import _normalise_spec, is_file_spec, resolve_target
from spbench.run.sandbox import SANDBOX_UID, SandboxLimits, bwrap_command, sandbox_status
from spbench.system.memory import MALLOC_DEFAULTS, user_chose
from spbench.wording import option

#: Seconds the model may take to import and construct unless told otherwise (``--load-timeout``).
DEFAULT_LOAD_TIMEOUT = 900.0
#: Folders (os.pathsep-separated) the sandbox shows writable, for tests whose plugins report what they
#: saw; recorded in run.json (``sandbox.shared``).  Never set it for a run whose scores count.
SHARE_ENV = "SPBENCH_SANDBOX_SHARE"
#: Seconds a task may wait for the model process to read it (a model that stopped reading its tasks).
SEND_TIMEOUT = 300.0
#: Environment variables the model process keeps (names, or prefixes ending in "_"); every other one
#: of the parent's (tokens, paths of the user's shell, ...) is withheld.
CHILD_ENV_KEEP = (
    "PATH",
    "HOME",
    "USER",
    "LOGNAME",
    "LANG",
    "LANGUAGE",
    "TZ",
    "TERM",
    "TMPDIR",
    "TEMP",
    "TMP",
    "SHELL",
    "PWD",
    "VIRTUAL_ENV",
    "CONDA_PREFIX",
    "LD_LIBRARY_PATH",
    "PYTHONPATH",
    "PYTHONHASHSEED",
    "PYTHONUTF8",
    "PYTHONDONTWRITEBYTECODE",
    "MPLBACKEND",
    "MPLCONFIGDIR",
    "XDG_CACHE_HOME",
    "LC_",
    "OMP_",
    "MKL_",
    "OPENBLAS_",
    "KMP_",
    "CUDA_",
    "NVIDIA_",
    "CUBLAS_",
    "CUDNN_",
    "NCCL_",
    "TORCH_",
    "HF_",
    "TRANSFORMERS_",
    "TIMM_",
    "YOLO_",
    "ULTRALYTICS_",
    "SPBENCH_",
    "MALLOC_",
    "GLIBC_TUNABLES",
    "TQDM_",
    "COVERAGE_",
    "COV_CORE_",
)


#: glibc malloc settings the model process starts with unless the user set their own
#: (:mod:`spbench.system.memory`): the EfficientNet probe's evaluation made 13 million page faults and
#: spent 31 of its 85 CPU seconds in the kernel with glibc's defaults; with large blocks kept,
#: 0.5 million, 2.6 s, 54 -> 27 s wall, byte-identical predictions.  (A 32 MiB mmap threshold,
#: glibc's dynamic ceiling, is not enough: 32 images at 224 px make 50 MB activations.)
CHILD_MALLOC_DEFAULTS = MALLOC_DEFAULTS


def child_environment(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """The parent's environment less what the model process does not need (:data:`CHILD_ENV_KEEP`),
    plus :data:`CHILD_MALLOC_DEFAULTS` where the parent sets none of the ``MALLOC_`` variables."""
    environ = dict(os.environ if environ is None else environ)
    names = tuple(k for k in CHILD_ENV_KEEP if not k.endswith("_"))
    prefixes = tuple(k for k in CHILD_ENV_KEEP if k.endswith("_"))
    kept = {k: v for k, v in environ.items() if k in names or k.startswith(prefixes)}
    if not user_chose(environ):
        kept.update(CHILD_MALLOC_DEFAULTS)
    return kept


def _proc_children() -> dict[int, list[int]]:
    """Linux: parent pid -> child pids of every process (from /proc/PID/stat)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2 :].split()
        if len(fields) > 1 and fields[1].isdigit():
            children.setdefault(int(fields[1]), []).append(int(entry))
    return children


def descendants(pid: int) -> list[int]:
    """Every living descendant of ``pid`` (Linux; empty elsewhere)."""
    if not os.path.isdir("/proc"):
        return []
    tree, found, stack = _proc_children(), [], [pid]
    while stack:
        for child in tree.get(stack.pop(), []):
            found.append(child)
            stack.append(child)
    return found


def _module_location(target: str) -> list[Path]:
    """Where the top-level module of a ``module:Attr`` target lives (found without running any of it)."""
    top = target.split(":", 1)[0].split(".", 1)[0]
    try:
        found = importlib.machinery.PathFinder.find_spec(top)
    except (ImportError, ValueError):
        return []
    if found is None or found.origin in (None, "built-in", "frozen"):
        return []
    if found.submodule_search_locations:
        return [Path(p) for p in found.submodule_search_locations]
    return [Path(found.origin)]


#: Files that make a folder a run folder, a dataset or a parent of one: never shown to a model.
_RUN_MARKERS = ("truth.csv", "predictions.parquet", "run.json", "plan.json", "index.json", "samples.csv")


def _holds_answers(folder: Path, depth: int = 3) -> bool:
    """Whether ``folder`` (up to ``depth`` levels down, at most a few thousand entries) holds a run folder,
    a truth table or an image cache's index; an unreadable or huge folder counts as holding one."""
    seen = 0
    stack = [(folder, 0)]
    while stack:
        current, level = stack.pop()
        try:
            entries = list(os.scandir(current))
        except OSError:
            return True
        for entry in entries:
            seen += 1
            if seen > 5000 or entry.name in _RUN_MARKERS:
                return True
            if level < depth and entry.is_dir(follow_symlinks=False):
                stack.append((Path(entry.path), level + 1))
    return False


def option_path_problem(path: Path, protected: Iterable[str | Path] = ()) -> str | None:
    """Why the option path ``path`` may not be shown to the model (None: it may, read-only).

    An option naming a file or folder (a weights file, a model folder) is shown to the model, but never
    one that is, holds or lies in a protected place (the run folder, the image and dataset caches, the
    samples' image folders), the file system root or a home folder, nor a folder that holds a run or a
    truth table: a submission's options cannot open the answers."""
    resolved = path.resolve()
    homes = {Path.home().resolve(), Path("/").resolve(), Path("/tmp").resolve()}
    if resolved in homes:
        return f"{path}: a model option may not name {resolved} (it would show the model everything under it)"
    for place in protected:
        place = Path(place).resolve()
        if resolved == place or place in resolved.parents or resolved in place.parents:
            return f"{path}: a model option may not name a path that is in or holds {place}"
    if resolved.is_dir() and _holds_answers(resolved):
        return f"{path}: the folder holds a run, a truth table or a cache index; name the weights themselves"
    if resolved.is_file() and resolved.name in _RUN_MARKERS:
        return f"{path}: a model option may not name a run's or a dataset's {resolved.name}"
    return None


def plugin_paths(
    spec: str, model_kwargs: dict[str, Any] | None = None, protected: Iterable[str | Path] = ()
) -> list[Path]:
    """The paths the sandbox shows read-only for ``spec``: the plugin file (or the folder of its module,
    found without importing it) and every option whose value is an existing path (declared weights),
    unless :func:`option_path_problem` refuses it (a PluginError naming the option)."""
    paths: list[Path] = []
    if is_file_spec(spec):
        paths.append(Path(spec.rsplit(":", 1)[0]))
    else:
        try:
            target = resolve_target(spec)
        except PluginError:
            target = spec  # the model process reports the unknown name
        if not is_file_spec(target):
            paths += _module_location(target)
        else:
            paths.append(Path(target.rsplit(":", 1)[0]))
    for key, value in (model_kwargs or {}).items():
        if isinstance(value, str) and ("/" in value or value.startswith(".")) and os.path.exists(value):
            problem = option_path_problem(Path(value), protected)
            if problem:
                raise PluginError(f"model option {key}={value!r}: {problem}")
            paths.append(Path(value))
    return paths


#: Environment variables naming weight caches (torch hub, Hugging Face) the sandbox shows read-only.
WEIGHT_CACHE_ENV = ("TORCH_HOME", "HF_HOME", "HF_HUB_CACHE", "HUGGINGFACE_HUB_CACHE", "TRANSFORMERS_CACHE")


def weight_caches(protected: Iterable[str | Path] = ()) -> list[Path]:
    """The folders of :data:`WEIGHT_CACHE_ENV` that are set and exist (and that no rule of
    :func:`option_path_problem` refuses): pretrained weights, read-only; ``~/.cache`` itself is not shown."""
    found = []
    for name in WEIGHT_CACHE_ENV:
        value = os.environ.get(name)
        if value and os.path.isdir(value) and option_path_problem(Path(value), protected) is None:
            found.append(Path(value))
    return found


#: The folders of spbench's cache that hold what models make for themselves, writable in the sandbox and kept
#: across runs: the paper models' checkpoints, grasp-yolo's checkpoints, the attribute model's rendered corpus,
#: the frozen backbones' feature cache.  Nothing of a dataset, a split or a run lives there.
MODEL_CACHES = ("paper-models", "checkpoints", "attributes", "baseline-features")


def cache_base() -> Path:
    """``$SPBENCH_CACHE``, default ``~/.cache/spbench`` (of the parent: the sandbox's home is a throw-away /tmp)."""
    env = os.environ.get("SPBENCH_CACHE")
    return Path(env).expanduser().absolute() if env else Path.home() / ".cache" / "spbench"


def model_caches() -> list[Path]:
    """The :data:`MODEL_CACHES` folders under :func:`cache_base`."""
    return [cache_base() / name for name in MODEL_CACHES]


@dataclass
class ModelProcess:
    """Handle on the model process: ``python -m spbench.run`` (:func:`spbench.run.child.main`), inside
    the bubblewrap sandbox of :mod:`spbench.run.sandbox` where the machine has one.

    It is started with :mod:`subprocess` (no multiprocessing, no pickle either way), without the parent's
    argv and with a reduced environment (:data:`CHILD_ENV_KEEP`); its settings are its first task.  It
    resolves and imports the plugin itself, within ``load_timeout``; the parent never imports a plugin.
    With everything it started it is killed at the end (:meth:`close`).  ``mode="describe"`` only imports
    the plugin and reports its metadata (:func:`describe_model`).
    """

    spec: str
    model_kwargs: dict[str, Any]
    seed: int = 0
    load_timeout: float | None = DEFAULT_LOAD_TIMEOUT
    network: bool = False
    limits: SandboxLimits | None = None
    inputs: Path | None = None  # the run's inputs folder, read-only at /inputs in the sandbox
    read_only: tuple[str | Path, ...] = ()  # more paths to show read-only (declared weights)
    protected: tuple[str | Path, ...] = ()  # paths no option may show (the run folder, the caches, the images' folders)
    mode: str = "model"
    metadata: dict[str, Any] = field(default_factory=dict)
    environment: dict[str, Any] = field(default_factory=dict)
    trainable: bool = False
    sandbox: dict[str, Any] = field(default_factory=dict)
    pipe_bytes: int = 1 << 16  # capacity of the results pipe

    def __post_init__(self) -> None:
        self.limits = self.limits or SandboxLimits()
        self.sandbox = sandbox_status()
        task_read, task_write = os.pipe()
        result_read, result_write = os.pipe()
        argv = [sys.executable, "-m", "spbench.run", str(task_read), str(result_write)]
        sandboxed = self.sandbox["kind"] == "bubblewrap"
        if sandboxed:
            writable = model_caches()
            for folder in writable:
                with suppress(OSError):
                    folder.mkdir(parents=True, exist_ok=True)
            shared = [Path(p) for p in os.environ.get(SHARE_ENV, "").split(os.pathsep) if p]
            writable += shared
            shown = [*plugin_paths(self.spec, self.model_kwargs, self.protected), *map(Path, self.read_only)]
            shown += weight_caches(self.protected)
            argv = bwrap_command(
                argv,
                read_only=shown,
                writable=writable,
                inputs=self.inputs,
                network=self.network,
                limits=self.limits,
            )
            self.sandbox = {
                **self.sandbox,
                "limits": self.limits.to_dict(),
                "uid": SANDBOX_UID,
                "read_only": sorted({str(p.resolve()) for p in shown}),
            }
            if shared:  # recorded: a folder the model could write to (and read) outside its sandbox
                self.sandbox["shared"] = [str(p) for p in shared]
        else:
            self.sandbox = {**self.sandbox, "limits": self.limits.to_dict()}
        env = child_environment()
        if sandboxed:  # the writable caches are bound at the parent's path; HOME=/tmp would put them elsewhere
            env["SPBENCH_CACHE"] = str(cache_base())
        self._last_count = 0.0
        keep = [task_read, result_write]
        if sandboxed:  # bubblewrap reads its arguments from a memfd: its command line names no path
            args_fd = os.memfd_create("spbench-bwrap-args")
            os.write(args_fd, b"".join(a.encode() + b"\0" for a in argv[1 : argv.index("--")]))
            os.lseek(args_fd, 0, os.SEEK_SET)
            argv = [argv[0], "--args", str(args_fd), *argv[argv.index("--") :]]
            keep.append(args_fd)
        try:
            self._process = subprocess.Popen(
                argv,
                pass_fds=tuple(keep),
                env=env,
                stdin=subprocess.DEVNULL,
                start_new_session=not sandboxed,
                close_fds=True,
            )
        finally:
            for fd in keep:
                os.close(fd)
        os.set_blocking(task_write, False)
        self._channel = wire.Channel(result_read, task_write)
        self.pipe_bytes = _widen_pipe(result_read)
        try:  # a name registered in this process (register_builtin) is unknown to the model process
            target = _normalise_spec(resolve_target(self.spec))
        except PluginError:
            target = self.spec  # the model process says what is wrong with it
        options = {
            "spec": target,
            "model_kwargs": self.model_kwargs,
            "seed": self.seed,
            "network": self.network,
            "sandboxed": sandboxed,
            "limits": self.limits.to_dict(),
            "mode": self.mode,
        }
        self.send("start", options)
        doing = f"loading model {self.spec!r}"
        message = self.receive(self.load_timeout, doing=doing, limit="load_timeout")
        if self.mode == "describe":
            self.metadata = {"described": message}
            return
        if message[0] == "load_error":
            self.close()
            raise PluginError(message[1])
        _, self.metadata, self.environment, self.trainable = message
        self.environment.setdefault("isolation", {}).update(
            {"argv": "withheld", "environment_variables": f"{len(env)} of {len(os.environ)} passed"}
        )

    @property
    def pid(self) -> int:
        return self._process.pid

    def send(self, *task: object) -> None:
        try:
            self._channel.send(task, wait=SEND_TIMEOUT)
        except TimeoutError:
            raise self.timed_out(SEND_TIMEOUT, doing="reading its next task", limit="timeout") from None
        except (BrokenPipeError, OSError):
            pass  # the child died; receive() reports how

    def _count_processes(self) -> None:
        """Stop a model with more processes than its limit (checked at most twice a second)."""
        cap = self.limits.processes if self.limits else None
        now = time.monotonic()
        if not cap or now - self._last_count < 0.5:
            return
        self._last_count = now
        found = len(descendants(self._process.pid))
        if found > cap + 2:  # bubblewrap's own two processes
            self.kill()
            raise PluginError(
                f"model {self.spec!r} started {found} processes, more than its limit of {cap}; it was stopped "
                "(raise it with --limit processes=N)"
            )

    def poll(self, wait: float | None) -> bool:
        """Whether a message (or the end of a dead child's pipe) can be read within ``wait`` seconds.

        Waits in slices of half a second, counting the model's processes between them
        (:meth:`_count_processes`), so a long ``fit`` is watched too."""
        deadline = None if wait is None else time.monotonic() + wait
        while True:
            self._count_processes()
            left = None if deadline is None else max(deadline - time.monotonic(), 0.0)
            try:
                if self._channel.poll(0.5 if left is None else min(0.5, left)):
                    return True
            except (OSError, wire.MalformedMessage):
                return True  # receive() reports it
            if deadline is not None and time.monotonic() >= deadline:
                return False

    def timed_out(self, timeout: float | None, *, doing: str, limit: str = "timeout") -> PluginTimeoutError:
        """Stop the child and describe why: it did not answer within ``timeout`` seconds (the option
        that sets it: ``limit``, a :data:`spbench.wording.OPTIONS` name)."""
        self.kill()
        return PluginTimeoutError(
            f"model {self.spec!r} did not finish {doing} within {timeout:g} s; "
            f"it was stopped (raise {option(limit)} if it is just slow)"
        )

    def receive(self, timeout: float | None, *, doing: str, limit: str = "timeout") -> tuple[Any, ...]:
        """The next message from the child; PluginTimeoutError / PluginCrashError otherwise."""
        if not self.poll(timeout):
            raise self.timed_out(timeout, doing=doing, limit=limit)
        try:
            # a frame of JSON and numpy arrays (spbench.run.wire), never unpickled: the model process runs plugin code
            return self._channel.receive(0, wire.MAX_MESSAGE_BYTES)
        except wire.FrameTooLarge:
            self.kill()
            raise wire.MalformedMessage(
                f"the model process of {self.spec!r} sent a message of more than {wire.MAX_MESSAGE_BYTES} "
                f"bytes while {doing}; it was stopped (its outputs are too large: features of at most 8 192 "
                "values per sample)"
            ) from None
        except wire.MalformedMessage:
            self.kill()
            raise
        except (EOFError, TimeoutError, OSError):
            try:
                code = self._process.wait(5)
            except subprocess.TimeoutExpired:
                code = None
            how = f"exit code {code}" if code is None or code >= 0 else f"signal {-code}"
            if code is not None and code > 128 and self.sandbox.get("kind") == "bubblewrap":
                how = f"signal {code - 128}"
            raise PluginCrashError(
                f"the model process of {self.spec!r} died ({how}) while {doing} "
                "(out of memory, or over a --limit? a crash in native code?)"
            ) from None

    def kill_descendants(self) -> int:
        """SIGKILL every process the model started (they are all its descendants: it is a subreaper)."""
        pid, killed = self._process.pid, 0
        for _ in range(10):  # a process may fork while its siblings are killed: repeat until none is left
            found = descendants(pid)
            if not found:
                break
            for child in found:
                with suppress(OSError):
                    os.kill(child, signal.SIGKILL)
                    killed += 1
            time.sleep(0.01)
        with suppress(OSError):  # and whatever else is in its process group
            if os.getpgid(pid) == pid:
                os.killpg(pid, signal.SIGKILL)
        return killed

    def alive(self) -> bool:
        return self._process.poll() is None

    def kill(self) -> None:
        if self.alive():
            self.kill_descendants()
            with suppress(OSError):
                self._process.kill()
        with suppress(subprocess.TimeoutExpired):
            self._process.wait(5)

    def close(self) -> None:
        """Ask the child to stop; kill it (and all it started) if it does not within a few seconds."""
        if self.alive():
            # While the model process lives, what it started is its descendant (it is a subreaper); once it
            # exits they are orphans of init.  (In the sandbox its pid namespace takes them along anyway.)
            self.kill_descendants()
            self.send("stop")
            with suppress(subprocess.TimeoutExpired):
                self._process.wait(5)
        self.kill()
        self._channel.close()


def describe_model(spec: str, *, load_timeout: float | None = 60.0) -> tuple[dict[str, Any] | None, list[str]]:
    """Import ``spec`` in a model process (never here) and return its metadata (a dict) or the problems."""
    metadata, problems, _ = describe_model_options(spec, load_timeout=load_timeout)
    return metadata, problems


def describe_model_options(
    spec: str, *, load_timeout: float | None = 60.0
) -> tuple[dict[str, Any] | None, list[str], list[dict[str, Any]]]:
    """:func:`describe_model` and the constructor options the plugin takes (dicts of
    :class:`spbench.plugin.ModelOption`), all read in the model process."""
    proc = ModelProcess(spec, {}, load_timeout=load_timeout, mode="describe")
    try:
        _, metadata, problems, *rest = proc.metadata["described"]
        options = rest[0] if rest and isinstance(rest[0], list) else []
        return metadata, list(problems), [o for o in options if isinstance(o, dict)]
    finally:
        proc.close()


def _widen_pipe(fd: int) -> int:
    """Ask Linux for a 1 MiB pipe buffer (the default 64 KiB holds ~9 batch outputs); its size in bytes."""
    try:
        import fcntl  # lazy: POSIX only (Linux pipe sizes)

        set_size, get_size = getattr(fcntl, "F_SETPIPE_SZ", 1031), getattr(fcntl, "F_GETPIPE_SZ", 1032)
        try:
            fcntl.fcntl(fd, set_size, 1 << 20)
        except OSError:  # above /proc/sys/fs/pipe-max-size: keep the default
            pass
        return int(fcntl.fcntl(fd, get_size))
    except (ImportError, OSError):
        return 1 << 16
