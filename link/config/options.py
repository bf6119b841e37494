"""Options declared once: flags, config-file keys and --help derived from frozen dataclasses.

A configuration type is a frozen dataclass whose fields are declared with `opt()`: default,
help, unit and (rarely) a flag name of its own. Its __post_init__ validates. From it:

- `Options.add_to(parser)` adds one flag per field (nested dataclasses by prefix, e.g.
  `--current-speed`), every help line ending in the default and unit;
- `Options.tables(namespace)` turns the flags given into tables, {section: {key: value}};
- `build(cls, table)` makes the dataclass from a table (a TOML/JSON section or the flags),
  refusing unknown keys and ill-typed values by name;
- `Options.argv(tables)` renders tables back into flags, which is how a launcher passes
  options through to the two processes without declaring any of them itself.

Tables hold values in the units the flags show (degrees where a field stores radians, via
`opt(shown=DEG)`); `build` converts once, so a table rendered to flags and parsed again gives
the same floats bit for bit (floats are rendered with repr).

Layering, lowest first: the dataclass defaults, a scenario's tables, a preset, a config file,
the flags (`merge`). The pattern is pydantic-settings' without its machinery: argparse,
tomllib and dataclasses are enough here.
"""

from __future__ import annotations

import argparse
import dataclasses
import enum
import json
import math
import tomllib
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import MISSING, dataclass, field
from pathlib import Path
from typing import Any

Table = dict[str, Any]
DEG = ("deg", math.pi / 180.0)  # shown in degrees, stored in radians


class OptionError(ValueError):
    """A configuration key or value that does not fit its declaration."""


def opt(default: Any = MISSING, help: str = "", unit: str = "", *, flag: str | None = None,
        factory: Callable[[], Any] | None = None, shown: tuple[str, float] | None = None,
        table: Callable[[Mapping[str, float]], Any] | None = None, option: bool = True) -> Any:
    """A declared field. `flag`: the flag's name when not derived from the field's; `shown`:
    (unit, factor) when the flag and tables use another unit than the field (value = shown x
    factor); `table`: the field is a NAME=NUMBER table (repeatable flag) built by this
    function; `option=False`: not an option (set by the program)."""
    meta = {"help": help, "unit": unit, "flag": flag, "shown": shown, "table": table, "option": option}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True, slots=True)
class Section:
    """One configuration type in a command: its table's name and its flags' prefix."""

    name: str
    cls: type
    prefix: str = ""  # e.g. "fault-": --fault-loss


@dataclass(frozen=True, slots=True)
class Leaf:
    section: str
    path: tuple[str, ...]  # keys from the section's table down to the value
    flag: str
    kind: Any  # the field's type with None removed
    optional: bool
    default: Any
    help: str
    unit: str
    shown: tuple[str, float] | None
    table: Callable[[Mapping[str, float]], Any] | None
    enables: bool = False  # a flag that turns an optional nested table on or off

    @property
    def name(self) -> str:
        return ".".join((self.section, *self.path))

    @property
    def dest(self) -> str:
        return self.flag.removeprefix("--").replace("-", "_")


def _split_optional(hint: Any) -> tuple[Any, bool]:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            return args[0], len(args) < len(typing.get_args(hint))
    return hint, False


def _declared(cls: type) -> list[tuple[dataclasses.Field, Any, bool]]:
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if f.metadata.get("option", True):
            kind, optional = _split_optional(hints[f.name])
            out.append((f, kind, optional))
    return out


def _default(f: dataclasses.Field) -> Any:
    if f.default is not MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not MISSING else None


def leaves(section: Section) -> list[Leaf]:
    """The flags of a section, nested dataclasses flattened by prefix."""
    return list(_leaves(section.name, section.cls, (), "--" + section.prefix))


def _leaves(section: str, cls: type, path: tuple[str, ...], prefix: str) -> Iterable[Leaf]:
    for f, kind, optional in _declared(cls):
        meta = f.metadata
        flag = meta.get("flag") or prefix + f.name.replace("_", "-")
        common = dict(help=meta.get("help", ""), unit=meta.get("unit", ""), shown=meta.get("shown"),
                      table=meta.get("table"))
        if dataclasses.is_dataclass(kind) and meta.get("table") is None:
            if optional:  # on/off, then its own fields: --drag, --drag-cd
                yield Leaf(section, (*path, f.name), flag, bool, False, _default(f) is not None,
                           **common, enables=True)
            yield from _leaves(section, kind, (*path, f.name), flag + "-")
        else:
            yield Leaf(section, (*path, f.name), flag, kind, optional, _default(f), **common)


def _shown_default(leaf: Leaf) -> str:
    value = leaf.default
    if leaf.table is not None or (dataclasses.is_dataclass(value) and not leaf.enables):
        return "the paper's" if leaf.table is not None else ""
    if value is None:
        return "none"
    if isinstance(value, enum.Enum):
        return str(value.value)
    if isinstance(value, bool):
        return "on" if value else "off"
    if leaf.shown is not None:
        value = value / leaf.shown[1]
    return f"{value:g}" if isinstance(value, float) else str(value)


def _help(leaf: Leaf) -> str:
    unit = leaf.shown[0] if leaf.shown else leaf.unit
    unit = f" [{unit}]" if unit else ""
    return f"{leaf.help}{unit} (default: {_shown_default(leaf)})".lstrip()


def _number(kind: type, optional: bool) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        if optional and text.lower() == "none":
            return None
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'an integer' if kind is int else 'a number'}"
                                             f"{' or none' if optional else ''}, got {text!r}") from None
        return value
    parse.__name__ = kind.__name__  # argparse names it in "invalid int value"
    return parse


def _name_value(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not sep or not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"expects NAME=NUMBER, got {text!r}")
    return name.strip(), number


def _add_leaf(group: argparse._ArgumentGroup, leaf: Leaf) -> None:
    kw: dict[str, Any] = dict(dest=leaf.dest, default=argparse.SUPPRESS, help=_help(leaf))
    if leaf.table is not None:
        group.add_argument(leaf.flag, action="append", type=_name_value, metavar="NAME=VALUE", **kw)
    elif leaf.kind is bool:
        group.add_argument(leaf.flag, action=argparse.BooleanOptionalAction, **kw)
    elif isinstance(leaf.kind, type) and issubclass(leaf.kind, enum.Enum):
        # Checked by build() (an enum's _missing_ may take aliases), named in the metavar.
        group.add_argument(leaf.flag, metavar="{" + ",".join(str(e.value) for e in leaf.kind) + "}", **kw)
    elif leaf.kind in (int, float):
        group.add_argument(leaf.flag, type=_number(leaf.kind, leaf.optional),
                           metavar="N" if leaf.kind is int else "X", **kw)
    elif leaf.kind is Path:
        group.add_argument(leaf.flag, type=Path, metavar="FILE", **kw)
    else:
        group.add_argument(leaf.flag, **kw)


class Options:
    """The sections of one command, or of two commands joined (a launcher).

    Two sections may declare the same flag (both sides take --dt, --full-scale): it is added
    once and its value goes to every section that declares it.
    """

    def __init__(self, *sections: Section, without: Iterable[str] = ()) -> None:
        self.sections = tuple({s.name: s for s in reversed(sections)}.values())[::-1]  # each once
        self.excluded = frozenset(without)  # "section.key": options a launcher sets itself
        self.leaves = [leaf for s in self.sections for leaf in leaves(s) if leaf.name not in self.excluded]
        by_flag: dict[str, Leaf] = {}
        for leaf in self.leaves:
            first = by_flag.setdefault(leaf.flag, leaf)
            if (first.kind, first.optional, first.unit, first.shown) != (leaf.kind, leaf.optional, leaf.unit,
                                                                        leaf.shown) and first is not leaf:
                raise TypeError(f"{leaf.flag} means two things: {first.section}.{'.'.join(first.path)} "
                                f"and {leaf.section}.{'.'.join(leaf.path)}")
        self.flags = by_flag  # the first declaration of each flag: its help and type

    def without(self, names: Iterable[str]) -> Options:
        return Options(*self.sections, without=self.excluded | set(names))

    def add_to(self, parser: argparse.ArgumentParser) -> None:
        added: set[str] = {s for a in parser._actions for s in a.option_strings}
        for section in self.sections:
            group = parser.add_argument_group(f"{section.name} options")
            for leaf in self.leaves:
                if leaf.section == section.name and leaf.flag not in added:
                    _add_leaf(group, leaf)
                    added.add(leaf.flag)

    def tables(self, ns: argparse.Namespace) -> dict[str, Table]:
        """The flags given, as one table per section (a shared flag in each of its sections)."""
        out: dict[str, Table] = {}
        for leaf in self.leaves:
            if not hasattr(ns, leaf.dest):
                continue
            value = getattr(ns, leaf.dest)
            if leaf.table is not None:
                value = dict(value)
            elif isinstance(value, enum.Enum):
                value = value.value
            node = out.setdefault(leaf.section, {})
            for key in leaf.path[:-1]:
                node = node.setdefault(key, {})
                if node is False:
                    raise OptionError(f"{leaf.flag} given with --no-{leaf.path[-2].replace('_', '-')}")
            if leaf.enables:
                current = node.get(leaf.path[-1])
                node[leaf.path[-1]] = (current if isinstance(current, dict) else {}) if value else False
            else:
                node[leaf.path[-1]] = value
        return out

    def argv(self, tables: Mapping[str, Table]) -> list[str]:
        """Flags that give these tables (the inverse of tables(); unknown keys are not rendered:
        build the tables first to refuse them)."""
        out: list[str] = []
        for leaf in self.leaves:
            node: Any = tables.get(leaf.section, {})
            for key in leaf.path:
                node = node.get(key, MISSING) if isinstance(node, dict) else MISSING
            if node is MISSING:
                continue
            out += _render(leaf, node)
        return out


def _render(leaf: Leaf, value: Any) -> list[str]:
    if leaf.enables:
        on = value is not None and value is not False
        return [leaf.flag] if on else ["--no-" + leaf.flag.removeprefix("--")]
    if leaf.table is not None:
        return [x for name, v in value.items() for x in (leaf.flag, f"{name}={float(v)!r}")]
    if isinstance(value, bool):
        return [leaf.flag] if value else ["--no-" + leaf.flag.removeprefix("--")]
    if value is None:
        return [leaf.flag, "none"]
    if isinstance(value, enum.Enum):
        value = value.value
    return [leaf.flag, repr(value) if isinstance(value, float) else str(value)]


def merge(*tables: Mapping[str, Any] | None) -> Table:
    """Later tables override earlier ones, key by key, nested tables merged."""
    out: Table = {}
    for t in tables:
        for key, value in (t or {}).items():
            if isinstance(value, Mapping) and isinstance(out.get(key), dict):
                out[key] = merge(out[key], value)
            else:
                out[key] = dict(value) if isinstance(value, Mapping) else value
    return out


def build(cls: type, table: Mapping[str, Any] | None, source: str = "config") -> Any:
    """The dataclass `cls` from a table of its declared keys (in shown units)."""
    table = table or {}
    if not isinstance(table, Mapping):
        raise OptionError(f"{source} must be a table of keys, got {table!r}")
    declared = {f.name: (f, kind, optional) for f, kind, optional in _declared(cls)}
    unknown = sorted(set(table) - set(declared))
    if unknown:
        raise OptionError(f"unknown key(s) {', '.join(unknown)} in {source}; known: {', '.join(declared)}")
    kwargs = {name: _convert(*declared[name], value, f"{source}.{name}") for name, value in table.items()}
    try:
        return cls(**kwargs)
    except TypeError as e:
        raise OptionError(f"bad value in {source}: {e}") from None


def _convert(f: dataclasses.Field, kind: Any, optional: bool, value: Any, where: str) -> Any:
    meta = f.metadata
    if meta.get("table") is not None:
        if not isinstance(value, Mapping):
            raise OptionError(f"{where} must be a table of NAME = NUMBER")
        return meta["table"](value)
    if dataclasses.is_dataclass(kind):
        if optional and value in (None, False):
            return None
        return build(kind, {} if value is True else value, where)
    if value is None and optional:
        return None
    if isinstance(kind, type) and issubclass(kind, enum.Enum):
        try:
            return kind(value)
        except ValueError:
            choices = ", ".join(str(e.value) for e in kind)
            what = where.rsplit(".", 1)[-1].replace("_", " ")
            raise OptionError(f"unknown {what} {value!r}; choose from {choices}") from None
    if kind is float and isinstance(value, int | float) and not isinstance(value, bool):
        shown = meta.get("shown")
        return float(value) * shown[1] if shown else float(value)
    if kind is Path and isinstance(value, str | Path):
        return Path(value)
    if kind in (int, bool, str) and type(value) is kind:
        return value
    name = getattr(kind, "__name__", str(kind))
    raise OptionError(f"{where} must be {'none or ' if optional else ''}{name}, got {value!r}")


MAX_DEPTH = 16  # nesting of a config's tables: the deepest declared is 3 (plant.current.seed)


def parse_table(raw: bytes, path: Path | str, what: str = "config") -> Table:
    """A TOML (`path` ends .toml) or JSON document holding one table, nested at most MAX_DEPTH
    deep. (The file is read by link.description.scenarios.read_table, which bounds it.)"""
    try:
        text = raw.decode("utf-8")
        data = tomllib.loads(text) if Path(path).suffix == ".toml" else json.loads(text)
    except RecursionError:  # both parsers recurse per nesting level
        raise OptionError(f"{what} {path} is nested too deeply (at most {MAX_DEPTH} levels)") from None
    except ValueError as e:  # UnicodeDecodeError, TOMLDecodeError and JSONDecodeError among them
        raise OptionError(f"cannot read {what} {path}: {e}") from None
    if not isinstance(data, dict):
        raise OptionError(f"{what} {path} must hold a table (a JSON object)")
    if _depth(data) > MAX_DEPTH:
        raise OptionError(f"{what} {path} is nested too deeply (at most {MAX_DEPTH} levels)")
    return data


def _depth(value: Any) -> int:
    """Nesting of tables and arrays; iterative, so a deep document cannot exhaust the stack."""
    deepest, todo = 0, [(value, 1)]
    while todo:
        node, depth = todo.pop()
        children = node.values() if isinstance(node, dict) else node if isinstance(node, list) else ()
        for child in children:
            if isinstance(child, dict | list):
                if depth + 1 > MAX_DEPTH:
                    return depth + 1
                todo.append((child, depth + 1))
        deepest = max(deepest, depth)
    return deepest
