"""The GraspSynth object catalogue: load, validate and evaluate part geometry.

The catalogue is data (``benchmark/data/catalogue.yaml``).  Each object type
names its grasp type, shape family, dimension ranges in centimetres, primitive
parts whose sizes and positions are arithmetic expressions over those
dimensions, an appearance (palette, pattern, material) and one sentence of
reasoning naming size and shape.  This module turns the file into frozen
dataclasses and evaluates the part expressions for concrete dimensions; it
imports neither pybullet nor any renderer.
"""

from __future__ import annotations

import ast
import operator
import re
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any, cast

import numpy as np
import yaml

from spbench.errors import InvalidInputError, describe_ids
from spbench.vocabulary import load_vocabulary

PRIMITIVES = {"cylinder": 2, "capsule": 2, "sphere": 1, "box": 3}
PATTERNS = ("solid", "two_tone", "label_band", "stripe", "border", "dots")
MATERIALS = ("matte", "glossy", "metal")
MIN_TYPES_PER_GRASP = 4
_HEX = re.compile(r"^#[0-9a-fA-F]{6}$")
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_SIZE_IN_CM = re.compile(r"\d+(\.\d+)?\s*cm\b")


class CatalogueError(InvalidInputError):
    """The object catalogue file is malformed or breaks an invariant."""


# --------------------------------------------------------------------------- expressions
_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}


def _compile_expr(text: str | float) -> ast.AST:
    """Parse one size/position expression; only numbers, names, + - * / and unary minus."""
    node = ast.parse(str(text), mode="eval").body

    def check(n: ast.AST) -> None:
        if isinstance(n, ast.BinOp) and type(n.op) in _BINOPS:
            check(n.left)
            check(n.right)
        elif isinstance(n, ast.UnaryOp) and isinstance(n.op, (ast.USub, ast.UAdd)):
            check(n.operand)
        elif isinstance(n, ast.Constant) and isinstance(n.value, (int, float)) or isinstance(n, ast.Name):
            pass
        else:
            raise ValueError(f"unsupported element {ast.dump(n)[:40]!r}")

    check(node)
    return node


def _names(node: ast.AST) -> set[str]:
    return {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}


def _eval(node: ast.AST, env: dict[str, float]) -> float:
    if isinstance(node, ast.Constant):
        return float(node.value)  # type: ignore[arg-type]  # _parse admits numeric constants only
    if isinstance(node, ast.Name):
        return float(env[node.id])
    if isinstance(node, ast.UnaryOp):
        value = _eval(node.operand, env)
        return -value if isinstance(node.op, ast.USub) else value
    assert isinstance(node, ast.BinOp)  # _parse admits nothing else
    return float(_BINOPS[type(node.op)](_eval(node.left, env), _eval(node.right, env)))


def evaluate_expression(text: str | float, dims: dict[str, float]) -> float:
    """Value (cm) of a catalogue expression such as ``"height*0.4+1"`` for ``dims``."""
    return _eval(_compile_expr(text), dims)


# --------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class Part:
    """One primitive of an object type; sizes/positions are expressions in cm."""

    name: str
    prim: str
    size: tuple[str, ...]
    at: tuple[str, str, str]
    color: int
    axis: str = "z"


@dataclass(frozen=True)
class Appearance:
    """Palette (hex colours indexed by parts), pattern and material names."""

    palette: tuple[str, ...]
    pattern: str
    material: str


@dataclass(frozen=True)
class ResolvedPart:
    """A part with concrete geometry: ``size`` and ``at`` in metres."""

    name: str
    prim: str
    size: tuple[float, ...]
    at: tuple[float, float, float]
    color: int
    axis: str


@dataclass(frozen=True)
class ObjectType:
    """One object type of the catalogue."""

    name: str
    grasp_type: str
    shape_family: str
    dims: tuple[tuple[str, float, float], ...]  # (name, low_cm, high_cm)
    parts: tuple[Part, ...]
    appearance: Appearance
    reasoning: str

    @property
    def dim_names(self) -> tuple[str, ...]:
        return tuple(d[0] for d in self.dims)

    @property
    def has_handle(self) -> bool:
        """True for types with a loop or T handle (a shape attribute)."""
        return any(p.name.startswith(("handle", "t_handle")) for p in self.parts)

    def sample_dims(self, rng: np.random.Generator) -> dict[str, float]:
        """Draw every dimension uniformly from its range (cm)."""
        return {name: float(rng.uniform(lo, hi)) for name, lo, hi in self.dims}

    def mid_dims(self) -> dict[str, float]:
        """The centre of every dimension range (cm)."""
        return {name: (lo + hi) / 2 for name, lo, hi in self.dims}

    def resolve(self, dims: dict[str, float]) -> tuple[ResolvedPart, ...]:
        """Concrete parts for dimensions ``dims`` (cm in, metres out)."""
        out = []
        for p in self.parts:
            size = tuple(evaluate_expression(s, dims) / 100.0 for s in p.size)
            ax, ay, az = (evaluate_expression(a, dims) / 100.0 for a in p.at)  # a point: always 3
            at = (ax, ay, az)
            out.append(ResolvedPart(p.name, p.prim, size, at, p.color, p.axis))
        return tuple(out)


@dataclass(frozen=True)
class Catalogue:
    """All object types, the grasp rules and the vocabulary they use."""

    version: str
    vocabulary: str
    rules: dict[str, Any]
    object_types: tuple[ObjectType, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.object_types)

    def __len__(self) -> int:
        return len(self.object_types)

    def get(self, name: str) -> ObjectType:
        for o in self.object_types:
            if o.name == name:
                return o
        raise CatalogueError(f"unknown object type {name!r}; the catalogue has {describe_ids(self.names)}")

    def by_grasp(self) -> dict[str, tuple[str, ...]]:
        """Grasp type -> object type names, in vocabulary order."""
        vocab = load_vocabulary(self.vocabulary)
        return {g: tuple(o.name for o in self.object_types if o.grasp_type == g) for g in vocab.ids}


# --------------------------------------------------------------------------- extents
def part_extents(parts: tuple[ResolvedPart, ...]) -> np.ndarray:
    """Axis-aligned bounding box of resolved parts in the object frame: (2, 3) m, rows min/max."""
    lo, hi = [], []
    for p in parts:
        c = np.asarray(p.at, dtype=np.float64)
        if p.prim == "box":
            half = np.asarray(p.size) / 2
        elif p.prim == "sphere":
            half = np.full(3, p.size[0] / 2)
        else:
            r = p.size[0] / 2
            length = p.size[1] + (p.size[0] if p.prim == "capsule" else 0.0)
            half = np.array([length / 2, r, r]) if p.axis == "x" else np.array([r, r, length / 2])
        lo.append(c - half)
        hi.append(c + half)
    return np.stack([np.min(lo, axis=0), np.max(hi, axis=0)])


def size_attributes(obj: ObjectType, dims: dict[str, float]) -> dict[str, float]:
    """Size attributes (cm) of one drawn instance: sorted bounding-box extents.

    ``size_max_cm`` >= ``size_mid_cm`` >= ``size_min_cm``; the smallest extent
    is usually the dimension the hand closes on.
    """
    box = part_extents(obj.resolve(dims))
    ext = np.sort((box[1] - box[0]) * 100.0)[::-1]
    return {"size_max_cm": float(ext[0]), "size_mid_cm": float(ext[1]), "size_min_cm": float(ext[2])}


# --------------------------------------------------------------------------- loading
def _parse(data: dict[str, Any], source: str) -> tuple[Catalogue, list[str]]:
    problems: list[str] = []
    if not isinstance(data, dict) or "objects" not in data:
        raise CatalogueError(f"{source}: expected a mapping with 'version', 'vocabulary', 'rules', 'objects'")
    vocab = load_vocabulary(str(data.get("vocabulary", "v1")))
    objects = []
    for n, raw in enumerate(data["objects"]):
        where = f"{source}: objects[{n}] ({raw.get('name', '?')!r})"
        missing = [
            k
            for k in ("name", "grasp_type", "shape_family", "dims", "parts", "appearance", "reasoning")
            if k not in raw
        ]
        if missing:
            problems.append(f"{where}: missing fields {', '.join(missing)}")
            continue
        name = str(raw["name"])
        if not _NAME.match(name):
            problems.append(f"{where}: name must be snake_case")
        if raw["grasp_type"] not in vocab.ids:
            problems.append(
                f"{where}: grasp type {raw['grasp_type']!r} not in vocabulary {vocab.name} ({', '.join(vocab.ids)})"
            )
        dims = []
        for dname, rng in dict(raw["dims"]).items():
            try:
                lo, hi = float(rng[0]), float(rng[1])
            except (TypeError, ValueError, IndexError):
                problems.append(f"{where}: dimension {dname!r} must be [low, high] in cm, found {rng!r}")
                continue
            if not (0 < lo <= hi):
                problems.append(f"{where}: dimension {dname!r} needs 0 < low <= high cm, found [{lo}, {hi}]")
            dims.append((str(dname), lo, hi))
        dim_names = {d[0] for d in dims}
        app = raw["appearance"]
        palette = tuple(str(c) for c in app.get("palette", ()))
        if not palette or not all(_HEX.match(c) for c in palette):
            problems.append(f"{where}: appearance.palette must be a non-empty list of '#rrggbb', found {palette}")
        if app.get("pattern") not in PATTERNS:
            problems.append(f"{where}: pattern {app.get('pattern')!r}; expected one of {', '.join(PATTERNS)}")
        if app.get("material") not in MATERIALS:
            problems.append(f"{where}: material {app.get('material')!r}; expected one of {', '.join(MATERIALS)}")
        parts = []
        for k, rp in enumerate(raw["parts"]):
            pw = f"{where}: parts[{k}]"
            prim = rp.get("prim")
            if prim not in PRIMITIVES:
                problems.append(f"{pw}: prim {prim!r}; expected one of {', '.join(PRIMITIVES)}")
                continue
            size, at = list(rp.get("size", [])), list(rp.get("at", []))
            if len(size) != PRIMITIVES[prim] or len(at) != 3:
                problems.append(f"{pw}: {prim} needs size of length {PRIMITIVES[prim]} and at of length 3")
                continue
            for expr in size + at:
                try:
                    unknown = _names(_compile_expr(expr)) - dim_names
                except (SyntaxError, ValueError) as exc:
                    problems.append(f"{pw}: cannot parse expression {expr!r} ({exc})")
                    continue
                if unknown:
                    problems.append(
                        f"{pw}: expression {expr!r} uses unknown dimensions {sorted(unknown)}; "
                        f"the type defines {sorted(dim_names)}"
                    )
            color = int(rp.get("color", 0))
            if not 0 <= color < max(len(palette), 1):
                problems.append(f"{pw}: color index {color} outside the palette of {len(palette)}")
            axis = str(rp.get("axis", "z"))
            if axis not in ("x", "z"):
                problems.append(f"{pw}: axis must be 'x' or 'z', found {axis!r}")
            parts.append(
                Part(
                    str(rp.get("name", f"part{k}")),
                    prim,
                    tuple(str(s) for s in size),
                    cast(tuple[str, str, str], tuple(str(a) for a in at)),  # 3 long, or a problem above
                    color,
                    axis,
                )
            )
        if not parts:
            problems.append(f"{where}: needs at least one part")
        reasoning = str(raw["reasoning"])
        if not _SIZE_IN_CM.search(reasoning):
            problems.append(f"{where}: reasoning must name a size in cm, found {reasoning!r}")
        objects.append(
            ObjectType(
                name,
                str(raw["grasp_type"]),
                str(raw["shape_family"]),
                tuple(dims),
                tuple(parts),
                Appearance(palette, str(app.get("pattern")), str(app.get("material"))),
                reasoning,
            )
        )
    cat = Catalogue(str(data.get("version", "")), vocab.name, dict(data.get("rules", {})), tuple(objects))
    return cat, problems


def validate_catalogue(cat: Catalogue, *, min_types_per_grasp: int = MIN_TYPES_PER_GRASP) -> list[str]:
    """Invariants of a benchmark catalogue; returns one line per problem (empty if valid)."""
    problems = []
    names = [o.name for o in cat.object_types]
    dups = sorted({n for n in names if names.count(n) > 1})
    if dups:
        problems.append(f"duplicate object type names {describe_ids(dups)}")
    for grasp, types in cat.by_grasp().items():
        if len(types) < min_types_per_grasp:
            problems.append(
                f"grasp type {grasp!r} has {len(types)} object types; at least "
                f"{min_types_per_grasp} are needed so that two can be unseen"
            )
        if grasp not in cat.rules:
            problems.append(f"grasp type {grasp!r} has no rule in 'rules'")
    for o in cat.object_types:
        for dims in (o.mid_dims(), {d: lo for d, lo, _ in o.dims}, {d: hi for d, _, hi in o.dims}):
            bad = [p.name for p in o.resolve(dims) if min(p.size) <= 0]
            if bad:
                problems.append(f"object type {o.name!r}: parts {bad} have non-positive size at dims {dims}")
                break
    return problems


def parse_catalogue(
    data: dict[str, Any], *, source: str = "catalogue", min_types_per_grasp: int = MIN_TYPES_PER_GRASP
) -> Catalogue:
    """Build and validate a catalogue from its dict form; raise CatalogueError listing every problem."""
    cat, problems = _parse(data, source)
    if not problems:
        problems = [f"{source}: {p}" for p in validate_catalogue(cat, min_types_per_grasp=min_types_per_grasp)]
    if problems:
        raise CatalogueError(problems)
    return cat


@cache
def _builtin() -> Catalogue:
    text = resources.files("spbench.data").joinpath("catalogue.yaml").read_text()
    return parse_catalogue(yaml.safe_load(text), source="benchmark/data/catalogue.yaml")


def load_catalogue(path: str | Path | None = None) -> Catalogue:
    """The built-in GraspSynth v1 catalogue, or a catalogue YAML file at ``path``."""
    if path is None:
        return _builtin()
    path = Path(path)
    if not path.is_file():
        raise CatalogueError(f"{path}: catalogue file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise CatalogueError(f"{path}: cannot parse YAML ({exc})") from None
    return parse_catalogue(data, source=str(path))
