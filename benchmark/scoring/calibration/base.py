"""The calibrator protocol (``fit`` → ``transform``), its errors, the registry of
protocol names and the JSON round trip (:func:`calibrator_from_dict`,
:func:`load_calibrator`).

A saved calibrator is ``{"format": "spbench-calibrator/1", "calibrator": name,
"params": {...}, "state": {...} | null}``.  Files written before the format id
was renamed say ``"schema": "spbench.calibrator/1"`` instead; they still load.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Self, TypeVar

from numpy.typing import ArrayLike

from spbench.errors import InvalidInputError
from spbench.io import write_json_atomic
from spbench.scoring.calibration.numerics import FloatArray

#: A JSON object as :func:`json.loads` returns it (its values' types are whatever the file holds).
JsonDict = dict[str, Any]

#: Identifier of the JSON layout written by :meth:`Calibrator.save`, under the key ``"format"``
#: (the ``spbench-<kind>/<n>`` style of every other spbench file).
CALIBRATOR_FORMAT = "spbench-calibrator/1"
#: The same layout's identifier before it was renamed, under the key ``"schema"``: still read,
#: never written.
CALIBRATOR_SCHEMA = "spbench.calibrator/1"


class CalibrationNeedsFeaturesError(InvalidInputError):
    """A feature-based calibrator (DAC) was given predictions without features."""


class NotFittedError(InvalidInputError):
    """``transform`` (or ``save``) was called on a calibrator that was not fitted."""


class Calibrator:
    """Common shape of the calibrators: ``fit`` → ``transform``, JSON round trip.

    Subclasses set :attr:`name` (the protocol name, key of :data:`CALIBRATORS`)
    and :attr:`needs_features`, and implement ``fit``, ``transform``,
    ``get_params`` and the private ``_state`` / ``_load_state`` pair.
    """

    name: str = ""
    #: Whether ``fit`` / ``transform`` need the model's ``features``.
    needs_features: bool = False

    n_classes_: int | None = None

    # -- interface
    def fit(
        self, probs: ArrayLike, labels: ArrayLike, features: ArrayLike | None = None
    ) -> Self:  # pragma: no cover - abstract
        raise NotImplementedError

    def transform(self, probs: ArrayLike, features: ArrayLike | None = None) -> FloatArray:  # pragma: no cover
        raise NotImplementedError

    def fit_transform(self, probs: ArrayLike, labels: ArrayLike, features: ArrayLike | None = None) -> FloatArray:
        """``fit`` then ``transform`` the same data."""
        return self.fit(probs, labels, features).transform(probs, features)

    def get_params(self) -> JsonDict:
        """Constructor arguments as a JSON-able dict (``type(self)(**params)``)."""
        raise NotImplementedError  # pragma: no cover

    @property
    def is_fitted(self) -> bool:
        return self.n_classes_ is not None

    # -- serialisation
    def to_dict(self) -> JsonDict:
        """JSON-able description: format id, calibrator name, params and fitted state
        (``None`` when not fitted)."""
        return {
            "format": CALIBRATOR_FORMAT,
            "calibrator": self.name,
            "params": self.get_params(),
            "state": self._state() if self.is_fitted else None,
        }

    @classmethod
    def from_dict(cls, data: JsonDict, *, source: str = "calibrator dict") -> Self:
        """Rebuild a calibrator written by :meth:`to_dict` (must be of this class)."""
        cal = calibrator_from_dict(data, source=source)
        if not isinstance(cal, cls):
            raise InvalidInputError(f"{source}: holds a {type(cal).__name__} ('{cal.name}'), expected {cls.__name__}")
        return cal

    def save(self, path: str | Path) -> Path:
        """Write the fitted calibrator to ``path`` as JSON, atomically."""
        self._require_fitted("save")
        return write_json_atomic(path, self.to_dict())

    # -- helpers for subclasses
    def _state(self) -> JsonDict:  # pragma: no cover - abstract
        raise NotImplementedError

    def _load_state(self, state: JsonDict) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _require_fitted(self, action: str = "transform") -> None:
        if not self.is_fitted:
            raise NotFittedError(
                f"{type(self).__name__}: cannot {action} before fit; call "
                f"fit(probs_val, labels_val{', features_val' if self.needs_features else ''}) first"
            )

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


# --------------------------------------------------------------------------- registry and loading

C = TypeVar("C", bound=Calibrator)
T = TypeVar("T")

#: Protocol name → calibrator class.  Filled by :func:`register_calibrator` as the package
#: imports its modules (``temperature``, ``dirichlet``, ``density_aware``, in that order): importing
#: any part of :mod:`spbench.scoring.calibration` runs its ``__init__``, which imports all three.
CALIBRATORS: dict[str, type[Calibrator]] = {}


def register_calibrator(cls: type[C]) -> type[C]:
    """Class decorator: add ``cls`` to :data:`CALIBRATORS` under ``cls.name``."""
    taken = CALIBRATORS.get(cls.name)
    if not cls.name or (taken is not None and taken is not cls):
        raise ValueError(f"calibrator {cls.__name__}: name {cls.name!r} is empty or taken by {taken}; choose another")
    CALIBRATORS[cls.name] = cls
    return cls


def _fitted(value: T | None) -> T:
    """A fitted attribute narrowed from ``T | None``: for use after :meth:`Calibrator._require_fitted`."""
    if value is None:
        raise NotFittedError("calibrator: a fitted attribute is unset; call fit(probs_val, labels_val) first")
    return value


def calibrator_from_dict(data: JsonDict, *, source: str = "calibrator dict") -> Calibrator:
    """Rebuild any calibrator from :meth:`Calibrator.to_dict` output (fitted or not)."""
    if not isinstance(data, dict):
        raise InvalidInputError(f"{source}: expected a JSON object, found {type(data).__name__}")
    # "format" since spbench-calibrator/1; files written before say {"schema": "spbench.calibrator/1"}
    key = "format" if "format" in data else "schema"
    format_id = data.get(key, CALIBRATOR_FORMAT)
    if format_id not in (CALIBRATOR_FORMAT, CALIBRATOR_SCHEMA):
        raise InvalidInputError(
            f'{source}: unknown calibrator {key} {format_id!r}; expected "format": {CALIBRATOR_FORMAT!r} '
            f'(or, in files written before it was renamed, "schema": {CALIBRATOR_SCHEMA!r}); '
            "re-create it with Calibrator.save"
        )
    name = data.get("calibrator")
    if name not in CALIBRATORS:
        raise InvalidInputError(f"{source}: unknown calibrator {name!r}; expected one of {sorted(CALIBRATORS)}")
    params = dict(data.get("params") or {})
    try:
        if name == "density_aware" and params.get("base") is not None:
            base = params["base"]
            params["base"] = calibrator_from_dict(
                {"calibrator": base.get("calibrator"), "params": base.get("params")}, source=source
            )
        cal = CALIBRATORS[name](**params)
        if data.get("state") is not None:
            cal._load_state(data["state"])
    except InvalidInputError:
        raise
    except (TypeError, KeyError, ValueError, AttributeError) as exc:
        raise InvalidInputError(
            f"{source}: malformed {name} calibrator ({type(exc).__name__}: {exc}); re-create it with Calibrator.save"
        ) from None
    return cal


def load_calibrator(path: str | Path) -> Calibrator:
    """Load a calibrator saved with :meth:`Calibrator.save` (any of the three)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InvalidInputError(f"{path}: calibrator file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInputError(f"{path}: not a readable calibrator JSON file ({exc})") from None
    return calibrator_from_dict(data, source=str(path))
