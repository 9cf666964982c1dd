"""The maintainer's seal: a 256-bit secret, kept outside the repository, from which the sealed test scenes are drawn.

``spbench seal`` writes one (:func:`make_seal`) to ``$SPBENCH_SEAL``, else
``$XDG_CONFIG_HOME/spbench/seal.json`` (default ``~/.config/spbench/seal.json``): a JSON file
readable by its owner only (mode 0600), never replaced without ``force``, and never inside the
toolkit's folders, the Python environment or a cache, where a plugin could find it.  ``spbench leaderboard reproduce
--sealed`` reads it (:func:`load_seal`) and derives from it, with HMAC-SHA256 (:meth:`Seal.derive`),
the generator seed and the sample ids of each sealed draw (:mod:`spbench.submission.sealed`).  The
ledger records only the seal's id (:attr:`Seal.seal_id`, a hash that does not reveal the secret), so
one can tell which seal a sealed score was drawn with.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import hmac
import json
import os
import secrets
import stat
import sys
from dataclasses import dataclass, field
from pathlib import Path

from spbench.data.graspsynth import cache_root
from spbench.errors import InvalidInputError, OutputExistsError
from spbench.run.process import WEIGHT_CACHE_ENV

SEAL_FORMAT = "spbench-seal/1"
SEAL_ENV = "SPBENCH_SEAL"
#: Bits of the secret (drawn with :mod:`secrets`).
SEAL_BITS = 256
#: A seal file larger than this is not read.
MAX_SEAL_BYTES = 4096


def default_seal_path() -> Path:
    """``$SPBENCH_SEAL``, else ``$XDG_CONFIG_HOME/spbench/seal.json`` (default ``~/.config/spbench/seal.json``)."""
    env = os.environ.get(SEAL_ENV)
    if env:
        return Path(env).expanduser()
    config = os.environ.get("XDG_CONFIG_HOME")
    return (Path(config).expanduser() if config else Path.home() / ".config") / "spbench" / "seal.json"


@dataclass(frozen=True)
class Seal:
    """A loaded seal: the secret (never printed: ``repr`` hides it) and where it was read from."""

    secret: bytes = field(repr=False)
    path: Path

    @property
    def seal_id(self) -> str:
        """A public name of the seal: 16 hex digits of a domain-separated SHA-256 (not the secret)."""
        return hashlib.sha256(b"spbench-seal-id\0" + self.secret).hexdigest()[:16]

    def derive(self, label: str) -> bytes:
        """32 bytes of HMAC-SHA256 of ``label`` under the secret: one independent value per label."""
        return hmac.new(self.secret, label.encode("utf-8"), hashlib.sha256).digest()


def _public_roots() -> list[Path]:
    """Folders a plugin may read or that get published: the toolkit's own folders (the repository of an
    editable install, site-packages of a wheel), the Python environment and the weight caches (the sandbox
    shows them read-only), the user's cache folder and the data cache."""
    here = Path(__file__).resolve().parents[2]  # spbench/submission/seal.py -> the folder holding spbench/
    caches = [os.environ.get(name) for name in (*WEIGHT_CACHE_ENV, "XDG_CACHE_HOME")]
    roots = [here, Path(sys.prefix), Path(sys.base_prefix), Path.home() / ".cache", cache_root()]
    return [p.expanduser().resolve() for p in roots + [Path(c) for c in caches if c]]


def _check_location(path: Path) -> None:
    resolved = path.expanduser().resolve()
    for root in _public_roots():
        if resolved == root or root in resolved.parents:
            raise InvalidInputError(
                f"{path}: inside {root} (the toolkit's folders, the Python environment or a cache, which plugins or "
                "the published repository can read); keep the seal outside, e.g. in "
                f"{Path.home() / '.config' / 'spbench'} (the default) or where ${SEAL_ENV} points"
            )


def make_seal(path: str | Path | None = None, *, force: bool = False) -> Seal:
    """Draw a new 256-bit secret and write it to ``path`` (default :func:`default_seal_path`), mode 0600.

    An existing seal is never replaced without ``force`` (the sealed scores drawn with it could no longer be
    redrawn); the file appears complete or not at all.  Refuses a path inside the toolkit's folders or the
    data cache.
    """
    path = default_seal_path() if path is None else Path(path).expanduser()
    _check_location(path)
    if (path.exists() or path.is_symlink()) and not force:
        raise OutputExistsError(
            f"{path}: a seal exists already; it is kept (sealed scores drawn with it stay redrawable). Pass "
            "--force to replace it with a new secret, or choose another path (--path or $SPBENCH_SEAL)"
        )
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    secret = secrets.token_bytes(SEAL_BITS // 8)
    document = {
        "format": SEAL_FORMAT,
        "secret": secret.hex(),
        "created": _dt.date.today().isoformat(),
        "note": "spbench's sealed test scenes are drawn from this secret: keep it private and outside the "
        "repository; whoever reads it can render them",
    }
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(document, handle, indent=2)
            handle.write("\n")
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o600)  # whatever the umask
        if force:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # fails if a seal appeared meanwhile: never overwritten silently
            except FileExistsError:
                raise OutputExistsError(f"{path}: a seal appeared while this one was written; it is kept") from None
    finally:
        tmp.unlink(missing_ok=True)
    return Seal(secret=secret, path=path)


def load_seal(path: str | Path | None = None) -> Seal:
    """The seal at ``path`` (default :func:`default_seal_path`); refuses one that others can read."""
    path = default_seal_path() if path is None else Path(path).expanduser()
    if not path.is_file():
        raise InvalidInputError(
            f"{path}: no seal; make one with `spbench seal` (it writes {default_seal_path()}), or point --seal "
            f"or ${SEAL_ENV} at yours"
        )
    _check_location(path)
    info = path.stat()
    if stat.S_IMODE(info.st_mode) & 0o077:
        raise InvalidInputError(
            f"{path}: mode {stat.S_IMODE(info.st_mode):04o}, readable by others; a seal must be its owner's "
            f"only: chmod 600 {path} (and make a new one with `spbench seal --force` if others may have read it)"
        )
    if info.st_size > MAX_SEAL_BYTES:
        raise InvalidInputError(f"{path}: {info.st_size} bytes; a seal file is under {MAX_SEAL_BYTES} bytes")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InvalidInputError(f"{path}: not a seal file ({exc}); make one with `spbench seal`") from None
    hexed = data.get("secret") if isinstance(data, dict) else None
    try:
        secret = bytes.fromhex(hexed) if isinstance(hexed, str) else b""
    except ValueError:
        secret = b""
    if not isinstance(data, dict) or data.get("format") != SEAL_FORMAT or len(secret) != SEAL_BITS // 8:
        raise InvalidInputError(
            f"{path}: not a {SEAL_FORMAT} file with a {SEAL_BITS}-bit 'secret' in hex; make one with `spbench seal`"
        )
    return Seal(secret=secret, path=path)
