"""The one input-checking layer: YAML that cannot blow up, one-line messages that never
print a whole bad value, plain numbers, robot arrays, map sizes and output paths.

Everything here raises a project error (:mod:`aislemind._errors`) with a one-line
message; the command line prints it and exits 2.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import stat
from collections import deque
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, TypeVar

import numpy as np
import yaml
from numpy.typing import NDArray
from pydantic import AfterValidator, BaseModel, BeforeValidator, ValidationError

from ._errors import AislemindError, InputError, MapError

M = TypeVar("M", bound=BaseModel)
T = TypeVar("T")

__all__ = [
    "DEFAULT_MAX_CELLS",
    "MAX_ID",
    "MAX_YAML_BYTES",
    "MAX_YAML_NODES",
    "Coordinate",
    "Real",
    "as_robots",
    "check_map_size",
    "check_number",
    "cut",
    "good_id",
    "max_cells",
    "one_line",
    "parse_decimal",
    "prepare_output",
    "read_yaml",
    "skip_time_outliers",
    "validate",
    "write_text",
]

# -- messages ---------------------------------------------------------------------------
_CUT = 60

MAX_ID = 200
"""Longest goal, worker or robot id, characters."""


def good_id(ident: str) -> bool:
    """Whether an id (a goal's, a worker's, a robot's) is 1 to :data:`MAX_ID` printable
    characters, not blank: one rule for goals files, the service's topics and ``publish``."""
    return 0 < len(ident) <= MAX_ID and ident.isprintable() and bool(ident.strip())


def cut(value: object, limit: int = _CUT) -> str:
    """``repr(value)`` on one line, cut to about ``limit`` characters (a bad value can be huge).

    Containers are not rendered whole first: a deeply nested or aliased value costs at
    most ``limit`` characters of work per level shown.
    """
    text = _short_repr(value, limit)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _short_repr(value: object, limit: int, depth: int = 0) -> str:
    if depth > 4:
        return "…"
    if isinstance(value, (list, tuple)):
        open_, close = ("[", "]") if isinstance(value, list) else ("(", ")")
        parts: list[str] = []
        size = 0
        for v in value:
            if size > limit:
                parts.append("…")
                break
            s = _short_repr(v, limit, depth + 1)
            parts.append(s)
            size += len(s) + 2
        return open_ + ", ".join(parts) + close
    if isinstance(value, Mapping):
        parts = []
        size = 0
        for k, v in value.items():
            if size > limit:
                parts.append("…")
                break
            s = f"{_short_repr(k, limit, depth + 1)}: {_short_repr(v, limit, depth + 1)}"
            parts.append(s)
            size += len(s) + 2
        return "{" + ", ".join(parts) + "}"
    if isinstance(value, str) and len(value) > 4 * limit:
        value = value[: 4 * limit]
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 4 * limit:
        return f"<a {value.bit_length()}-bit integer>"
    try:
        return repr(value)
    except Exception:  # noqa: BLE001 - a hostile __repr__
        return f"<{type(value).__name__}>"


def one_line(text: str, limit: int = 300) -> str:
    """``text`` on one line (runs of white space, newlines too, become one blank), cut to ``limit``."""
    if len(text) > 4 * limit:
        text = text[: 4 * limit]
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


_one_line = one_line


# -- YAML ---------------------------------------------------------------------------------
MAX_YAML_BYTES = 16 * 1024 * 1024
"""Largest YAML file read (maps, layouts, goals, parameters, scenarios are far smaller)."""
MAX_YAML_NODES = 1_000_000
"""Most values a YAML document may expand to, aliases counted each time they are used."""
_MAX_YAML_DEPTH = 200


def read_yaml(path: str | Path, error: type[AislemindError], *, names: Sequence[str] = ()) -> Any:
    """Parse a YAML file, raising ``error`` with a one-line message on failure.

    Refused in one line: a file larger than :data:`MAX_YAML_BYTES`, a document that
    expands to more than :data:`MAX_YAML_NODES` values through anchors and aliases
    ("billion laughs"), nesting deeper than 200 levels, and recursive aliases.

    ``names``: keys whose unquoted values are names, read as written (YAML 1.1 makes
    ``off`` false, ``007`` the number 7 and ``1:30`` the number 90).
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            if stat.S_ISREG(os.fstat(fh.fileno()).st_mode) and os.fstat(fh.fileno()).st_size > MAX_YAML_BYTES:
                raise error(f"{path}: file too large for a YAML document ({os.fstat(fh.fileno()).st_size} bytes, limit {MAX_YAML_BYTES})")
            raw = fh.read(MAX_YAML_BYTES + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read file ({exc.strerror or exc})") from None
    if len(raw) > MAX_YAML_BYTES:
        raise error(f"{path}: file too large for a YAML document (more than {MAX_YAML_BYTES} bytes)")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start})") from None
    return load_yaml_text(text, str(path), error, names=names)


class _NamesLoader(yaml.SafeLoader):
    """A safe loader that reads the plain scalar values of some keys (``names``) as the text written."""

    names: frozenset[str] = frozenset()

    def construct_mapping(self, node, deep=False):
        out = super().construct_mapping(node, deep=deep)  # (merge keys flattened into node.value)
        last = {k.value: v for k, v in node.value if isinstance(k, yaml.ScalarNode) and k.value in self.names}
        for key, v in last.items():  # the value that won (the last one given for the key)
            if isinstance(v, yaml.ScalarNode) and v.style is None and v.tag in _NAME_TAGS and not isinstance(out.get(key), str):
                out[key] = v.value
        return out


_NAME_TAGS = frozenset(f"tag:yaml.org,2002:{t}" for t in ("bool", "int", "float", "timestamp"))


def load_yaml_text(text: str, where: str, error: type[AislemindError], *, names: Sequence[str] = ()) -> Any:
    """:func:`yaml.safe_load` with the limits of :func:`read_yaml` (``names``: see there)."""
    if names:
        loader: yaml.SafeLoader = _NamesLoader(text)
        loader.names = frozenset(names)
    else:
        loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_expansion(node, where, error)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        raise error(f"{where}: not valid YAML ({_one_line(str(exc), 200)})") from None
    except RecursionError:
        raise error(f"{where}: YAML nested too deeply") from None
    finally:
        loader.dispose()


def _no_key_twice(node: yaml.MappingNode, where: str, error: type[AislemindError]) -> None:
    """Refuse a mapping that gives a key twice (YAML keeps the last silently: a second
    ``goals:`` list would replace the first)."""
    seen: set[tuple[str, str]] = set()
    for k, _ in node.value:
        if not isinstance(k, yaml.ScalarNode):
            continue
        key = (k.tag, str(k.value))  # a second merge key '<<' too: PyYAML keeps only the last
        if key in seen:
            raise error(f"{where}: line {k.start_mark.line + 1}: key {cut(k.value)} given twice")
        seen.add(key)


def _check_expansion(root: yaml.Node, where: str, error: type[AislemindError]) -> None:
    """Refuse documents that expand (aliases counted at every use) beyond the limits."""
    memo: dict[int, tuple[int, int]] = {}  # node -> (expanded size, height)
    active: set[int] = set()

    def walk(node: yaml.Node, depth: int) -> tuple[int, int]:
        key = id(node)
        if key in memo:
            total, height = memo[key]
        else:
            if key in active:
                raise error(f"{where}: recursive YAML alias (a value that contains itself)")
            if depth > _MAX_YAML_DEPTH:
                raise error(f"{where}: YAML nested deeper than {_MAX_YAML_DEPTH} levels")
            if isinstance(node, yaml.SequenceNode):
                children: list[yaml.Node] = list(node.value)
            elif isinstance(node, yaml.MappingNode):
                children = [n for pair in node.value for n in pair]
                _no_key_twice(node, where, error)
            else:
                children = []
            active.add(key)
            total, height = 1, 0
            for child in children:
                s, h = walk(child, depth + 1)
                total += s
                height = max(height, h + 1)
                if total > MAX_YAML_NODES:
                    raise error(
                        f"{where}: YAML document expands to more than {MAX_YAML_NODES} values "
                        "(anchors and aliases used over and over: a 'billion laughs' document?)"
                    )
            active.discard(key)
            memo[key] = (total, height)
        if depth + height > _MAX_YAML_DEPTH:
            raise error(f"{where}: YAML nested deeper than {_MAX_YAML_DEPTH} levels")
        return total, height

    walk(root, 0)


def validate(model: type[M], data: Any, where: str, error: type[AislemindError]) -> M:
    """Validate ``data`` against ``model``; the first problem becomes a one-line ``error``."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors(include_url=False, include_input=False)
        first = errors[0]
        loc = ".".join(cut(p, 40) if not isinstance(p, (str, int)) else str(p)[:40] for p in first["loc"])
        msg = _one_line(first["msg"], 200)
        if first["type"] == "value_error":  # our own validators' words, without pydantic's prefix
            msg = msg.removeprefix("Value error, ")
        more = len(errors) - 1
        tail = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
        if not loc:  # the document itself
            if first["type"] in ("model_type", "dict_type"):
                msg = f"expected a mapping of names to values, got {_kind(data)}"
            raise error(f"{where}: {msg}{tail}") from None
        raise error(f"{where}: field '{loc}': {msg}{tail}") from None
    except RecursionError:
        raise error(f"{where}: data nested too deeply") from None


def _kind(value: object) -> str:
    """What a parsed document is, in words: 'nothing (an empty document)', 'a list', ..."""
    if value is None:
        return "nothing (an empty document)"
    names = {bool: "true or false", int: "a number", float: "a number", str: "a string", list: "a list"}
    return names.get(type(value), type(value).__name__)


def _no_bool(v: object) -> object:
    if isinstance(v, bool):
        raise ValueError("must be a number, not true/false")
    return v


Real = Annotated[float, BeforeValidator(_no_bool)]
"""A pydantic float that refuses ``true`` / ``false`` (pydantic reads them as 1.0 / 0.0)."""


def _coordinate(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError("must be a finite number")
    if abs(v) > _MAX_EXTENT:
        raise ValueError(f"must be within {_MAX_EXTENT:g} m of the origin")
    return v


Coordinate = Annotated[float, BeforeValidator(_no_bool), AfterValidator(_coordinate)]
"""A pydantic float for metres in a floorplan: finite, within 1e9 m, not true / false."""


# -- numbers ------------------------------------------------------------------------------
_DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf|infinity)", re.ASCII | re.IGNORECASE)


def parse_decimal(text: str) -> float:
    """A plain decimal number (``12``, ``-0.5``, ``1e3``, ``nan``, ``inf``) as float.

    Refuses what :class:`float` also accepts but no data file means: ``1_000``,
    non-ASCII digits, embedded blanks. Raises ValueError.
    """
    s = text.strip()
    if len(s) > 400 or not _DECIMAL.fullmatch(s):
        raise ValueError(f"not a plain decimal number: {cut(text)}")
    return float(s)


def as_number(value: object) -> float | None:
    """A YAML number as float; also a plain decimal string (YAML 1.1 reads ``1e-2`` as a
    string; map_server and a parameters file mean a number). None for anything else
    (``true``, lists, ...)."""
    if isinstance(value, str):
        try:
            return parse_decimal(value)
        except ValueError:
            return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        return float(value)
    except OverflowError:
        return math.inf


def real_number(value: object, name: str, error: type[AislemindError] = InputError, *, finite: bool = True) -> float:
    """``value`` as float when it is a real number (int or float, not bool, not str); else ``error``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise error(f"{name} must be a number (got {cut(value)})")
    try:
        out = float(value)
    except OverflowError:
        raise error(f"{name} is too large (got {cut(value)})") from None
    if finite and not math.isfinite(out):
        raise error(f"{name} must be finite (got {cut(value)})")
    return out


def check_number(
    name: str, value: float | None, *, lo: float | None = None, hi: float | None = None,
    lo_open: bool = False, error: type[AislemindError] = InputError,
) -> float | None:
    """A command-line or API number: finite and within [lo, hi] (``lo_open``: > lo). None passes."""
    if value is None:
        return None
    v = real_number(value, name, error)
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise error(f"{name} must be {'>' if lo_open else '>='} {lo:g} (got {v:g})")
    if hi is not None and v > hi:
        raise error(f"{name} must be <= {hi:g} (got {v:g})")
    return v


# -- robots -------------------------------------------------------------------------------
def as_robots(robots: object, report: Any = None) -> NDArray[np.float64]:
    """Robot positions as a (k, 2) float array in metres, or :class:`InputError`.

    Accepted: None (no robots), an empty sequence, a (k, 2) array or sequence of
    (x, y) pairs, one (x, y) pair. Refused: strings, mappings, iterators and
    generators (they would be consumed), ragged or non-numeric rows, any other
    shape. Rows with a NaN or infinite value are dropped and counted in ``report``
    (a :class:`~aislemind.io.SkipReport`) when given.
    """
    if robots is None:
        return np.zeros((0, 2))
    if isinstance(robots, (str, bytes, bytearray, Mapping)) or not isinstance(robots, (Sequence, np.ndarray)):
        if not hasattr(robots, "__array__"):
            raise InputError(f"robots must be a (k, 2) array of x, y metres (got a {type(robots).__name__}: {cut(robots)})")
    try:
        pts = np.asarray(robots, dtype=float)
    except (TypeError, ValueError, OverflowError):  # dicts, text, ragged rows
        raise InputError(f"robots must be a (k, 2) array of x, y metres (got {cut(robots)})") from None
    if pts.size == 0:
        return np.zeros((0, 2))
    if pts.ndim == 1 and pts.shape[0] == 2:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"robots must be a (k, 2) array of x, y metres (got shape {pts.shape})")
    ok = np.isfinite(pts).all(axis=1)
    if not ok.all():
        if report is not None:
            for _ in range(int((~ok).sum())):
                report.add("robot position with a NaN or infinite value (dropped)")
        pts = pts[ok]
    return np.ascontiguousarray(pts)


# -- map sizes ----------------------------------------------------------------------------
DEFAULT_MAX_CELLS = 40_000_000
"""Largest grid built by default: about 4 GB of working memory for the graph (about 100
bytes a cell). Raise it with ``max_cells=``, ``--max-cells`` or ``AISLEMIND_MAX_CELLS``."""
BYTES_PER_CELL = 100
_MAX_EXTENT = 1e9  # metres: beyond, float64 metres lose the map's resolution


def max_cells(value: int | None = None) -> int:
    """The cell limit in force: ``value``, else ``$AISLEMIND_MAX_CELLS``, else the default."""
    if value is None:
        env = os.environ.get("AISLEMIND_MAX_CELLS")
        if env is None or not env.strip():
            return DEFAULT_MAX_CELLS
        try:
            value = int(parse_decimal(env))
        except (ValueError, OverflowError):
            raise InputError(f"AISLEMIND_MAX_CELLS must be a whole number of cells (got {cut(env)})") from None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(f"max_cells must be a positive whole number (got {cut(value)})")
    return int(value)


def check_map_size(where: str, rows: float, cols: float, resolution: float, limit: int | None = None) -> None:
    """Refuse, before allocating, a grid of ``rows`` x ``cols`` cells beyond the cell limit."""
    lim = max_cells(limit)
    cells = float(rows) * float(cols)
    if not math.isfinite(cells) or cells > lim:
        if not math.isfinite(cells):
            dims = "an unbounded number of cells"
        elif cols == 1:
            dims = f"{rows:.0f} cells"
        else:
            dims = f"{rows:.0f} x {cols:.0f} cells"
        need = f", about {_bytes(cells * BYTES_PER_CELL)} to build the graph" if math.isfinite(cells) else ""
        raise MapError(
            f"{where}: the map is {dims} at {resolution:g} m{need}; the limit is {lim} cells "
            f"(about {_bytes(lim * BYTES_PER_CELL)}; raise it with --max-cells or AISLEMIND_MAX_CELLS)"
        )


def _bytes(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e9 else f"{n / 1e6:.0f} MB" if n >= 1e6 else f"{n / 1e3:.0f} kB"


def check_map_frame(where: str, resolution: float, origin: Sequence[float], rows: int, cols: int) -> None:
    """Refuse a resolution or origin that puts the map beyond float precision (1e9 m)."""
    if not (math.isfinite(resolution) and 0 < resolution <= 1000.0):
        raise MapError(f"{where}: resolution must be between 0 and 1000 m a cell (got {resolution:g})")
    ox, oy = float(origin[0]), float(origin[1])
    reach = max(abs(ox), abs(oy)) + max(rows, cols) * resolution * 1.5
    if not (math.isfinite(reach) and reach <= _MAX_EXTENT):
        raise MapError(f"{where}: origin ({ox:g}, {oy:g}) and size put the map beyond {_MAX_EXTENT:g} m of the world origin")


# -- outputs ------------------------------------------------------------------------------
def prepare_output(path: str | Path, *inputs: str | Path | None, what: str = "output") -> Path:
    """Check an output path before any work: not a directory, not one of ``inputs``, and
    its folder creatable (made if missing). Raises :class:`InputError`."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a directory (give a file name for the {what})")
    for src in inputs:
        if src is None:
            continue
        try:
            same = path.exists() and Path(src).exists() and os.path.samefile(path, src)
        except OSError:
            same = False
        if same:
            raise InputError(f"{path}: the {what} would overwrite the input {src}")
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise InputError(f"{path}: cannot create the folder {parent}: a file of that name exists") from None
    except NotADirectoryError:
        raise InputError(f"{path}: cannot create the folder {parent}: part of the path is a file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot create the folder {parent} ({exc.strerror or exc})") from None
    return path


def prepare_picture(path: str | Path, *inputs: str | Path | None, what: str = "picture", animated: bool = False) -> Path:
    """:func:`prepare_output` for a picture, and before any work: a file type it can be
    written as (matplotlib's formats; an animation: the animated types Pillow writes) and a
    place it can be written to (a file is created there and removed again). Raises
    :class:`InputError`."""
    path = prepare_output(path, *inputs, what=what)
    kind = path.suffix.lower().lstrip(".")
    formats = _animation_formats() if animated else _picture_formats()
    if kind not in formats:
        problem = f"cannot be written as '.{kind}'" if kind else "needs a file extension naming its format"
        raise InputError(f"{path}: the {what} {problem} (use {', '.join('.' + f for f in formats)})")
    target = Path(os.path.realpath(path))  # a link's file: the probe removes what it made, not the link
    existed = target.exists()
    try:
        with path.open("ab"):
            pass
    except OSError as exc:
        raise InputError(f"{path}: cannot write the {what} ({exc.strerror or exc})") from None
    if not existed:
        target.unlink(missing_ok=True)
    return path


def _picture_formats() -> list[str]:
    """matplotlib's file types, less PGF where its TeX system is not installed (it fails only
    after the drawing)."""
    import shutil

    import matplotlib
    from matplotlib.backend_bases import FigureCanvasBase

    formats = sorted(FigureCanvasBase.get_supported_filetypes())
    if shutil.which(str(matplotlib.rcParams["pgf.texsystem"])) is None:
        formats.remove("pgf")
    return formats


def _animation_formats() -> list[str]:
    """The animated file types Pillow (matplotlib's PillowWriter) can write here."""
    from PIL import Image

    Image.init()
    known = {e.lstrip("."): f for e, f in Image.registered_extensions().items()}
    return [e for e in ("gif", "png", "apng", "webp", "tif", "tiff", "avif") if known.get(e) in Image.SAVE_ALL]


@contextlib.contextmanager
def saving(path: str | Path, what: str = "picture") -> Iterator[None]:
    """A context in which an OS error (disk full, permission) writing ``path`` becomes
    :class:`InputError` naming the file."""
    try:
        yield
    except OSError as exc:
        raise InputError(f"{path}: cannot write the {what} ({exc.strerror or exc})") from None


def write_text(path: str | Path, text: str, what: str = "output") -> None:
    """Write a whole text file; an OS error (disk full, permission) becomes :class:`InputError`."""
    path = Path(path)
    try:
        with path.open("w") as fh:
            fh.write(text)
    except OSError as exc:
        raise InputError(f"{path}: cannot write the {what} ({exc.strerror or exc})") from None


# -- time stamps ----------------------------------------------------------------------------
OUTLIER_WINDOW = 10
"""Records looked ahead to tell a glitched time stamp from a real jump of the clock."""


def skip_time_outliers(
    records: Iterable[tuple[float, T]], report: Any = None, reason: str = "record whose time is far ahead of the records after it (an outlier)",
    window: int = OUTLIER_WINDOW,
) -> Iterator[tuple[float, T]]:
    """Drop records whose time stamp runs far ahead of the records that follow (a glitch
    such as t = 1e9 in a 10 Hz stream), so that one bad stamp does not become the clock
    that every later record is behind.

    ``records`` yields ``(t, item)``. A record at time t is an outlier when one of the
    next ``window`` records, at u, lies between the last record kept (at s) and it, and
    t is more than :data:`OUTLIER_RATIO` times farther ahead of u than u is of s. A
    small step back (jitter, one late record) is left to the caller's "time does not
    advance" rule. Records are yielded in order, lazily (at most ``window + 1`` held);
    outliers are counted in ``report`` (``report.add(reason, line)``, the line from
    ``item[0]``). Non-finite times pass through for the caller to count.
    """
    buf: deque[tuple[float, T]] = deque()
    last = -math.inf
    it = iter(records)
    exhausted = False
    while True:
        while not exhausted and len(buf) <= window:
            try:
                buf.append(next(it))
            except StopIteration:
                exhausted = True
        if not buf:
            return
        t, item = buf.popleft()
        if math.isfinite(t) and t > last and _ahead(t, last, [u for u, _ in buf]):
            if report is not None:
                report.add(reason, _line_of(item))
            continue
        if math.isfinite(t) and t > last:
            last = t
        yield t, item


OUTLIER_RATIO = 10.0


def _ahead(t: float, last: float, later: list[float]) -> bool:
    """Whether t runs far ahead of the later times, seen from the last kept time."""
    below = [u for u in later if math.isfinite(u) and last < u < t]
    if not below:
        return False
    lo = last if math.isfinite(last) else min(below)  # the first record: pace from the ones after it
    return any(u > lo and t - u > OUTLIER_RATIO * (u - lo) for u in below)


def _line_of(item: object) -> int | None:
    line = getattr(item, "line", None)
    if line is None and isinstance(item, tuple) and item and isinstance(item[0], int):
        line = item[0]
    return line if isinstance(line, int) else None


# -- the estimator's arguments ---------------------------------------------------------------
def check_estimator_args(graph: object, params: object) -> None:
    """``Estimator(graph, params)``: a :class:`VoronoiGraph` and a :class:`Params` (or None)."""
    from .estimation import Params
    from .graph import VoronoiGraph

    if not isinstance(graph, VoronoiGraph):
        raise InputError(f"Estimator needs a VoronoiGraph (build_graph(grid, goals)), not {type(graph).__name__}")
    if params is not None and not isinstance(params, Params):
        raise InputError(f"Estimator params must be a Params (Params.preset(name)), not {type(params).__name__}")


def as_goal_arg(goal: object) -> Any:
    """``add_goal(goal)``: a :class:`Goal` or the id (str) of one in the graph; else GoalError."""
    from ._errors import GoalError
    from .graph import Goal

    if isinstance(goal, (Goal, str)):
        return goal
    raise GoalError(f"add_goal needs a Goal or a goal id (str), not {type(goal).__name__} {cut(goal)}")


# -- input files -------------------------------------------------------------------------------
MAX_TEXT_LINE = 1 << 20
"""Longest line of a text input (poses CSV) read, bytes; a longer one is an error, not a blown memory."""


def open_input(path: str | Path, what: str) -> Any:
    """Open an input file for binary reading, or :class:`InputError` in one line: missing,
    unreadable, a directory, or a device (``/dev/zero`` never ends). Pipes are fine."""
    path = Path(path)
    try:
        fh = path.open("rb")
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    mode = os.fstat(fh.fileno()).st_mode
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        fh.close()
        raise InputError(f"{path}: cannot read {what} (a device, not a file)")
    return fh


def text_lines(fh: Any, path: str | Path, what: str, limit: int = MAX_TEXT_LINE) -> Iterator[str]:
    """The lines of a binary file as UTF-8 text (a byte order mark first is dropped), each
    read in at most ``limit`` bytes; a longer line, bytes that are not UTF-8 or a read
    error is :class:`InputError`."""
    lineno = 0
    while True:
        try:
            raw = fh.readline(limit + 1)
        except OSError as exc:
            raise InputError(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
        if not raw:
            return
        lineno += 1
        if len(raw) > limit and not raw.endswith(b"\n"):
            raise InputError(f"{path}: {what}: line {lineno} is longer than {limit} bytes")
        try:
            yield raw.decode("utf-8-sig" if lineno == 1 else "utf-8")
        except UnicodeDecodeError as exc:
            raise InputError(f"{path}: {what}: line {lineno} is not UTF-8 text (byte {exc.start})") from None
