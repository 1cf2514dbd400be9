"""The bottom layer of every config: errors, declared keys, number checks, YAML reading.

A config section is declared once as a `Table` of `Key`s (name, kind, default, unit, range,
meaning). The same declaration validates a YAML mapping (`Table.read`) and writes the config
reference (`docs/config.md`, `quadcap config reference`), so the two cannot drift. Every error is a
`ConfigError` (a ValueError) with one line of the form
``airframe.rotors[2].f_max: expected a number >= f_min (0.0), got -1``.

This module imports nothing of quadcap.
"""

from __future__ import annotations

import math
import numbers
import os
import re
import secrets
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

SEED_LIMIT = 2**63  # seeds are 0 <= seed < 2**63 (signed 64-bit in HDF5 attributes)


def draw_seed() -> int:
    """A fresh seed, 0 <= seed < SEED_LIMIT: the one place every run draws its seed when none
    is given (the run prints and stores it)."""
    return secrets.randbelow(SEED_LIMIT)


CONFIG_SUFFIX = ".yaml"
MAX_CONFIG_BYTES = 1 << 20  # a config is a page of YAML, not a data set
MAX_LIST = 10_000  # longest list a config key may hold (checked before its elements)
MAX_DEPTH = 32  # deepest nesting of YAML collections (PyYAML composes recursively)
MAX_NAME = 40  # characters of a key or value quoted in a message
# libyaml's parser when PyYAML has it (5x faster on a long list), else the pure-Python one.
_BASE_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _DuplicateKey(Exception):
    """A mapping names a key twice (raised inside PyYAML's constructor, reported by read_yaml)."""

    def __init__(self, key: Any, first: int, second: int) -> None:
        super().__init__(key)
        self.key, self.first, self.second = key, first, second


class _Loader(_BASE_LOADER):  # type: ignore[misc, valid-type]
    """The safe loader, refusing a key given twice in one mapping (PyYAML keeps the last), with
    YAML 1.2's core schema for plain scalars (`_CORE_SCALARS`)."""

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            lines: dict[Any, int] = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                try:
                    if key in lines:
                        raise _DuplicateKey(key, lines[key], line)
                    lines[key] = line
                except TypeError:  # an unhashable key: PyYAML's own error reports it
                    break
        return super().construct_mapping(node, deep)

    def construct_core_int(self, node: Any) -> Any:
        """A YAML 1.2 core integer: decimal, 0o octal or 0x hexadecimal (YAML 1.1's 010 is 8,
        and construct_yaml_int reads it so); +-inf for one of more digits than Python converts
        (4,300): the number checks then name its key as not finite."""
        text = str(self.construct_scalar(node))
        sign, digits = (-1, text[1:]) if text.startswith("-") else (1, text.lstrip("+"))
        base = {"0o": 8, "0x": 16}.get(digits[:2], 10)
        try:
            return sign * int(digits[2:] if base != 10 else digits, base)
        except ValueError:  # more digits than Python converts (4,300)
            return -math.inf if sign < 0 else math.inf


# Plain scalars are resolved as YAML 1.2's core schema does, not as PyYAML's YAML 1.1: there
# 1:30 is the base-60 number 90, 0_2 is 2, 010 is 8, 0b11 is 3, yes/no/on/off are booleans,
# 2026-01-01 a date and 1e9 text. Here all of those but 010 (10) and 1e9 (a number) are text,
# which a number key then refuses with its name; 0x10 is 16 and 0o17 15, as in YAML 1.2.
_CORE_SCALARS = (
    ("tag:yaml.org,2002:bool", r"^(?:true|True|TRUE|false|False|FALSE)$", "tTfF"),
    ("tag:yaml.org,2002:int", r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$", "-+0123456789"),
    (
        "tag:yaml.org,2002:float",
        r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$",
        "-+.0123456789",
    ),
)
_YAML_11_ONLY = {t for t, _, _ in _CORE_SCALARS} | {"tag:yaml.org,2002:timestamp"}
_Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in rules if tag not in _YAML_11_ONLY]
    for first, rules in _BASE_LOADER.yaml_implicit_resolvers.items()
}
for _tag, _pattern, _first in _CORE_SCALARS:
    _Loader.add_implicit_resolver(_tag, re.compile(_pattern), list(_first))
_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_core_int)
_LOADER: Any = _Loader


class ConfigError(ValueError):
    """A config or argument value that quadcap cannot use; the message names it.

    A message about a config key starts with the key's path ("sim.seed: ..."), one about an
    argument of a library call with the parameter's name ("tolerance: ..."), and any other
    parameter it mentions is in backticks ("pass `force` to replace it"). The library never
    names a command-line option: the command line renders those names as its options."""


def memory_limit() -> float:
    """Bytes this process may use: the physical memory, or less under a limit (`ulimit -v`)."""
    try:
        limit = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        limit = 8e9
    try:
        import resource

        for which in (resource.RLIMIT_AS, resource.RLIMIT_DATA):
            soft = resource.getrlimit(which)[0]
            if soft != resource.RLIM_INFINITY:
                limit = min(limit, float(soft))
    except (ImportError, ValueError, OSError):  # pragma: no cover - non-POSIX
        pass
    return limit


def address_space_left() -> float:
    """Bytes of address space this process may still map under `ulimit -v` (RLIMIT_AS), or
    infinity without such a limit."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft == resource.RLIM_INFINITY:
            return math.inf
        with open("/proc/self/statm") as f:
            mapped = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (ImportError, ValueError, OSError):  # pragma: no cover - non-Linux
        return math.inf
    return float(soft - mapped)


# OpenBLAS (NumPy's) takes a 32 MB work buffer on its first LAPACK call and keeps it; without
# room for it under an address-space limit it prints its own message and exits, or retries
# for minutes holding the GIL (matplotlib's transforms in plot at 300 MB).
BLAS_BUFFER_BYTES = 40 << 20
_claimed: set[str] = set()


def claim_work_space(what: str, need: int, take: Callable[[], object]) -> None:
    """Takes a library's work space now, once per process and `what`, by calling `take`; a
    MemoryError naming `what` when the address-space limit leaves less than `need` bytes."""
    if what in _claimed:
        return
    room = address_space_left()
    if room < need:
        raise MemoryError(
            f"{what} needs about {need >> 20} MB of work space, "
            f"{max(room, 0) / 2**20:.0f} MB is left under the address-space limit"
        )
    take()
    _claimed.add(what)


def claim_blas_buffer() -> None:
    """NumPy's OpenBLAS work buffer, taken now (commands call this before any work)."""
    claim_work_space(
        "NumPy's BLAS", BLAS_BUFFER_BYTES, lambda: np.linalg.solve(np.eye(2), np.ones(2))
    )


def describe(value: Any) -> str:
    """A short repr for error messages (long values are cut)."""
    if isinstance(value, (list, tuple)) and len(value) > 8:
        return f"a list of {len(value)} items"
    if isinstance(value, dict) and len(value) > 8:
        return f"a mapping of {len(value)} keys"
    text = repr(value)
    return text if len(text) <= MAX_NAME else text[: MAX_NAME - 3] + "..."


def key_name(key: Any) -> str:
    """A config key as a message names it: as written when it is a short printable string,
    else escaped and cut (a key may hold a newline, or 200,000 characters)."""
    if isinstance(key, str) and key.isprintable() and len(key) <= MAX_NAME:
        return key
    return describe(key if isinstance(key, str) else str(key))


def check_number(
    value: Any,
    path: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    positive: bool = False,
    integer: bool = False,
    below: float | None = None,
) -> float:
    """`value` as a float (an int when `integer`), or ConfigError naming `path`. NumPy scalars
    count as numbers; `below` is a strict upper bound."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        hint = ""
        old = _yaml_11_number(value) if isinstance(value, str) else None
        if old is not None:  # 1_000, 1:30 (docs/config.md: Numbers)
            hint = f" (YAML 1.1 reads {old:g}; configs are YAML 1.2, where it is text: "
            hint += f"write {old:g})"
        raise ConfigError(f"{path}: expected a number, got {describe(value)}{hint}")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an int beyond every float
        finite = False
    value = float(value) if not isinstance(value, (int, np.integer)) else int(value)
    if not finite:
        raise ConfigError(f"{path}: expected a finite number, got {describe(value)}")
    if integer and value != int(value):
        raise ConfigError(f"{path}: expected a whole number, got {describe(value)}")
    if positive and value <= 0:
        raise ConfigError(f"{path}: expected a number > 0, got {describe(value)}")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{path}: expected a number >= {minimum:g}, got {describe(value)}")
    if maximum is not None and value > maximum:
        raise ConfigError(f"{path}: expected a number <= {maximum:g}, got {describe(value)}")
    if below is not None and value >= below:
        raise ConfigError(f"{path}: expected a number < {below:g}, got {describe(value)}")
    return int(value) if integer else float(value)


def _yaml_11_number(text: str) -> float | None:
    """The number YAML 1.1 reads in text that YAML 1.2 leaves text (1_000, 0b11, 1:30: base 60,
    90), or None."""
    try:  # ValueError: an integer of more digits than Python converts (sys.get_int_max_str_digits)
        value = yaml.load(text, Loader=yaml.SafeLoader)  # noqa: S506 - a safe loader
    except (yaml.YAMLError, ValueError):
        value = None
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            return float(value)
        except OverflowError:  # an int beyond every float
            return None
    return None


def check_list(value: Any, path: str, length: int | None = None, what: str = "numbers") -> list:
    """`value` as a list (length checked before the elements), or ConfigError."""
    want = f"a list of {length} {what}" if length is not None else f"a list of {what}"
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{path}: expected {want}, got {describe(value)}")
    if (length is not None and len(value) != length) or len(value) > MAX_LIST:
        raise ConfigError(f"{path}: expected {want}, got {len(value)} items")
    return list(value)


def plain(data: Any) -> Any:
    """A config mapping built in Python as plain YAML data: NumPy scalars and arrays become
    numbers and lists, tuples lists. Nesting deeper than MAX_DEPTH (a cycle included) and more
    than 100 MAX_LIST values in all are ConfigErrors."""
    budget = [100 * MAX_LIST]

    def convert(value: Any, path: str, depth: int) -> Any:
        budget[0] -= 1
        if budget[0] < 0:
            raise ConfigError(f"config: more than {100 * MAX_LIST:,} values in all, not a config")
        if depth > MAX_DEPTH:
            where = path if len(path) <= 60 else path[:57] + "..."
            raise ConfigError(f"{where}: nested deeper than {MAX_DEPTH} levels, not a config")
        if isinstance(value, np.ndarray):
            value = value.tolist() if value.ndim else value.item()
        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, dict):
            return {k: convert(v, f"{path}.{k}", depth + 1) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            if len(value) > MAX_LIST:  # left whole: the key's length check names it
                return list(value)
            return [convert(v, f"{path}[{i}]", depth + 1) for i, v in enumerate(value)]
        return value

    return {k: convert(v, str(k), 1) for k, v in data.items()}


# ---------------------------------------------------------------- declared keys

REQUIRED: Any = object()


@dataclass(frozen=True)
class Derived:
    """A default computed from other values (e.g. from the airframe); `text` documents it."""

    text: str


@dataclass(frozen=True)
class Key:
    """One config key. `kind` is one of number, integer, string, choice, vector (a number for
    every entry or a list of `length` numbers), list (exactly `length` numbers), table (a nested
    mapping), any (read by the caller)."""

    name: str
    kind: str
    default: Any = REQUIRED
    doc: str = ""
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    positive: bool = False
    below: float | None = None
    choices: tuple[str, ...] = ()
    length: int | None = None
    table: Table | None = None
    type_text: str = ""  # kind `any`: how the reference describes it

    def bounds(self) -> dict[str, Any]:
        return {
            "minimum": self.minimum,
            "maximum": self.maximum,
            "positive": self.positive,
            "below": self.below,
        }

    def read(self, value: Any, path: str) -> Any:
        """The validated value of this key (`value` is what the YAML holds)."""
        if self.kind in ("number", "integer"):
            return check_number(value, path, integer=self.kind == "integer", **self.bounds())
        if self.kind in ("string", "choice"):
            if not isinstance(value, str):
                raise ConfigError(f"{path}: expected a string, got {describe(value)}")
            if self.choices and value not in self.choices:
                raise ConfigError(
                    f"{path}: expected one of {', '.join(self.choices)}, got {describe(value)}"
                )
            return value
        if self.kind == "vector":
            if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
                return np.full(self.length or 1, check_number(value, path, **self.bounds()))
            if not isinstance(value, (list, tuple)) or len(value) != self.length:
                got = f"{len(value)} items" if isinstance(value, (list, tuple)) else describe(value)
                raise ConfigError(
                    f"{path}: expected a number or a list of {self.length} numbers, got {got}"
                )
            return self._numbers(value, path)
        if self.kind == "list":
            return self._numbers(check_list(value, path, self.length), path)
        if self.kind == "table":
            assert self.table is not None
            return self.table.read(value, path)
        return value  # kind "any": the caller validates

    def _numbers(self, items: Sequence[Any], path: str) -> np.ndarray:
        """Each item checked against the key's bounds, named by its index."""
        return np.array(
            [check_number(v, f"{path}[{i}]", **self.bounds()) for i, v in enumerate(items)]
        )

    def describe_type(self) -> str:
        if self.type_text:
            return self.type_text
        if self.kind == "vector":
            return f"number or list of {self.length} numbers"
        if self.kind == "list":
            return f"list of {self.length} numbers"
        if self.kind == "choice":
            return " \\| ".join(self.choices)
        if self.kind == "table":
            return "mapping"
        return self.kind

    def describe_range(self) -> str:
        parts = []
        if self.positive:
            parts.append("> 0")
        if self.minimum is not None:
            parts.append(f">= {self.minimum:g}")
        if self.maximum is not None:
            parts.append(f"<= {self.maximum:g}")
        if self.below is not None:
            parts.append("< 2^63" if self.below == SEED_LIMIT else f"< {self.below:g}")
        return ", ".join(parts)

    def describe_default(self) -> str:
        if self.default is REQUIRED:
            return "required"
        if isinstance(self.default, Derived):
            return self.default.text
        if self.default is None:
            return "none"
        if self.kind == "table":
            return "(see below)"
        if isinstance(self.default, bool):
            return "true" if self.default else "false"  # as YAML writes it
        if isinstance(self.default, np.ndarray):
            return str(self.default.tolist())
        return f"`{self.default}`" if isinstance(self.default, str) else str(self.default)


@dataclass(frozen=True)
class Values:
    """The validated keys of one mapping; `given` says which were in the YAML."""

    path: str
    values: dict[str, Any]
    given: frozenset[str]

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def key_path(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name


@dataclass(frozen=True)
class Table:
    """A config mapping: its keys in the order the reference lists them."""

    name: str
    doc: str
    keys: tuple[Key, ...]
    notes: str = ""
    extra: Callable[[str], bool] | None = field(default=None, compare=False)

    def key(self, name: str) -> Key:
        return next(k for k in self.keys if k.name == name)

    def read(self, data: Any, path: str) -> Values:
        """Validates `data` (a mapping or None for an absent section); unknown keys, missing
        required keys and bad values are ConfigErrors naming the key path."""
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(f"{path or 'config'}: expected a mapping, got {describe(data)}")
        names = [k.name for k in self.keys]
        for key in data:
            if key not in names:
                where = f"{path}.{key_name(key)}" if path else key_name(key)
                raise ConfigError(f"{where}: unknown key (allowed: {', '.join(names)})")
        values: dict[str, Any] = {}
        for k in self.keys:
            where = f"{path}.{k.name}" if path else k.name
            if k.name in data and data[k.name] is not None:
                values[k.name] = k.read(data[k.name], where)
            elif k.default is REQUIRED:
                raise ConfigError(f"{where}: missing (required: {k.describe_type()})")
            elif k.kind == "table" and k.default is not None:
                assert k.table is not None
                values[k.name] = k.table.read({}, where)
            elif k.default is None or isinstance(k.default, Derived) or k.kind == "any":
                values[k.name] = None if isinstance(k.default, Derived) else k.default
            else:  # a declared default is validated like a given value (scalars -> vectors)
                values[k.name] = k.read(k.default, where)
        return Values(path, values, frozenset(k for k in data if data[k] is not None))


def table_cell(text: str) -> str:
    """A Markdown table cell: a `|` not already escaped would end the cell."""
    return re.sub(r"(?<!\\)\|", r"\\|", text)


def reference(tables: Sequence[tuple[str, Table]]) -> str:
    """The Markdown config reference of `tables` ((path, table) pairs, nested ones included)."""
    out: list[str] = []

    def walk(path: str, table: Table, level: int) -> None:
        out.append(f"{'#' * level} `{path}`\n")
        out.append(table.doc + "\n")
        out.append("| key | type | unit | default | allowed | meaning |")
        out.append("| --- | --- | --- | --- | --- | --- |")
        nested = []
        for k in table.keys:
            cells = (k.describe_type(), k.unit, k.describe_default(), k.describe_range(), k.doc)
            out.append(f"| `{k.name}` | " + " | ".join(map(table_cell, cells)) + " |")
            if k.table is not None:
                nested.append((f"{path}.{k.name}", k.table))
        out.append("")
        if table.notes:
            out.append(table.notes + "\n")
        for p, t in nested:
            walk(p, t, level + 1)

    for path, table in tables:
        walk(path, table, 3)
    return "\n".join(out)


# ---------------------------------------------------------------- YAML files


# The files the command running reads, by real path: no output may replace one, even forced.
_inputs: set[str] = set()


def reads(path: str | Path) -> None:
    """Records `path` as an input of the command running (formats.hdf5.check_output refuses
    it as an output, forced or not: a report of run.h5 written to run.h5 would replace the
    file it reads)."""
    _inputs.add(os.path.realpath(path))


def is_input(path: str | Path) -> bool:
    return os.path.realpath(path) in _inputs


def forget_inputs() -> None:
    """A new command starts (the CLI's, in a process that may have run others)."""
    _inputs.clear()


def read_yaml(path: str | Path) -> dict[str, Any]:
    """The mapping at the top of a YAML file, or ConfigError naming the file (and the line of a
    syntax error). Aliases are refused: expanding nested ones can take exponential time."""
    path = Path(path)
    try:
        if path.is_dir():
            raise ConfigError(f"{path}: is a directory, expected a YAML config file")
        if path.exists() and not path.is_file():  # a pipe blocks the read, a device never ends
            raise ConfigError(f"{path}: not a regular file, expected a YAML config file")
        with path.open("rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
        reads(path)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{path}: larger than {MAX_CONFIG_BYTES >> 10} KiB, not a config")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{path}: not a text file (byte {exc.start} is not UTF-8); expected YAML"
        ) from None
    try:
        depth = 0
        for event in yaml.parse(text, Loader=_LOADER):
            line = event.start_mark.line + 1 if event.start_mark else "?"
            if isinstance(event, yaml.AliasEvent):
                raise ConfigError(f"{path}:{line}: YAML aliases (*name) are not allowed in configs")
            if isinstance(event, yaml.CollectionStartEvent):
                depth += 1
                if depth > MAX_DEPTH:
                    raise ConfigError(
                        f"{path}:{line}: nested deeper than {MAX_DEPTH} levels, not a config"
                    )
            elif isinstance(event, yaml.CollectionEndEvent):
                depth -= 1
        data = yaml.load(text, Loader=_LOADER)  # noqa: S506 - a safe loader
    except _DuplicateKey as exc:
        raise ConfigError(
            f"{path}:{exc.second}: key {key_name(exc.key)} given twice (first on line "
            f"{exc.first}); YAML would keep only the last"
        ) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else str(path)
        raise ConfigError(f"{where}: not valid YAML ({exc.problem or exc.context})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({describe(str(exc))})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {describe(data)}")
    return data


def resolve_path(name: Any, key: str, base: Path) -> Path:
    """A file name from a config (relative to the config's folder `base`)."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{key}: expected a file name, got {describe(name)}")
    path = Path(name).expanduser()
    return path if path.is_absolute() else base / path


def package_version() -> str:
    """The installed quadcap's version ("unknown" in a source tree never installed)."""
    from importlib.metadata import PackageNotFoundError, version  # slow to load: only here

    try:
        return version("quadcap")
    except PackageNotFoundError:
        return "unknown"


PACKAGED = Path(__file__).parent / "configs"


def packaged_configs() -> list[str]:
    """Names of the configs shipped with quadcap (without the suffix)."""
    return sorted(p.stem for p in PACKAGED.glob(f"*{CONFIG_SUFFIX}"))


def packaged_config(name: str) -> Path:
    """Path of a packaged config by name (``paper``, ``hexa-pnpnpn.yaml``, ...)."""
    stem = name[: -len(CONFIG_SUFFIX)] if name.endswith(CONFIG_SUFFIX) else name
    if stem not in packaged_configs():
        raise ConfigError(
            f"{name}: no such packaged config (have: {', '.join(packaged_configs())})"
        )
    return PACKAGED / f"{stem}{CONFIG_SUFFIX}"


def find_config(name: str) -> Path:
    """CONFIG as given on the command line: an existing file, else a packaged config's name."""
    path = Path(name)
    if path.exists():
        return path
    if "/" not in name:
        try:
            return packaged_config(name)
        except ConfigError:
            pass
    raise ConfigError(
        f"{name}: no such file, nor a packaged config (`quadcap config list`: "
        f"{', '.join(packaged_configs())})"
    )
