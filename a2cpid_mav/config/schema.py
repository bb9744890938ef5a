"""Generic loader: a YAML mapping into a tree of frozen dataclasses, validated once.

Each leaf field is declared with :func:`setting`, which records its unit, its documentation and its
bounds in the dataclass field metadata; the loader checks types, bounds and choices and rejects keys it
does not know. Errors name the file, the dotted key and what was expected, and all of a file's errors are
reported together.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import sys
import types
import typing
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin

import yaml

from a2cpid_mav.errors import ConfigError

__all__ = [
    "FieldDoc",
    "YamlMapping",
    "as_float",
    "commented_yaml",
    "from_mapping",
    "is_finite_number",
    "iter_field_docs",
    "load_yaml_mapping",
    "setting",
    "to_mapping",
    "where_key_written",
    "where_written",
]

T = TypeVar("T")


def setting(
    default: Any,
    *,
    unit: str,
    doc: str,
    min: float | None = None,
    max: float | None = None,
    min_exclusive: bool = False,
    check: Callable[[Any], str | None] | None = None,
) -> Any:
    """Declare a leaf config field with its unit ("1" for dimensionless), documentation and bounds;
    ``check``, if given, says what is wrong with a value of the right type (None when nothing is)."""
    meta = {"unit": unit, "doc": doc, "min": min, "max": max, "min_exclusive": min_exclusive, "check": check}
    return dataclasses.field(default=default, metadata=meta)


def section(factory: Any, *, doc: str) -> Any:
    """Declare a nested section (a dataclass) with its documentation."""
    return dataclasses.field(default_factory=factory, metadata={"doc": doc})


@dataclasses.dataclass(frozen=True)
class FieldDoc:
    """One documented leaf key: dotted path, unit, documentation, default and bounds."""

    key: str
    unit: str
    doc: str
    default: Any
    bounds: str


class YamlMapping(dict[Any, Any]):
    """A mapping read from a YAML file that remembers where each of its keys was written, so that an
    error about a key can name its line. ``where`` maps a key to (file, 1-based line); a mapping built
    in code, or a key added to one, has no entry, and errors about it name no line."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.where: dict[Any, tuple[str, int]] = {}


def where_written(data: Mapping[Any, Any], key: Any, source: str = "") -> str:
    """`` (line N)`` if ``data`` was read from YAML and knows where ``key`` was written, else ``""``.
    The file is named too, unless ``source`` (the text the error starts with) already names it."""
    located = data.where.get(key) if isinstance(data, YamlMapping) else None
    if located is None:
        return ""
    file, line = located
    return f" (line {line})" if file in source else f" ({file}, line {line})"


def where_key_written(data: Mapping[Any, Any], dotted_key: str, source: str = "") -> str:
    """:func:`where_written` for a key given by its dotted path from ``data`` (``roll.static.kp``)."""
    *sections, key = dotted_key.split(".")
    mapping: Any = data
    for name in sections:
        mapping = mapping.get(name) if isinstance(mapping, Mapping) else None
    return where_written(mapping, key, source) if isinstance(mapping, Mapping) else ""


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's SafeLoader, except that:

    - a key given twice in one mapping is an error, not the last one winning: PyYAML keeps the last one
      silently, so a setting written twice would be decided by its position in the file. Keys brought
      in by a merge (``<<: *anchor``) may be overridden, as YAML means them to be;
    - every mapping is a :class:`YamlMapping` that knows the line of each of its keys.
    """

    def __init__(self, text: str, file: str) -> None:
        super().__init__(text)
        self.file = file

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        _refuse_duplicate_keys(self, node)
        return super().construct_mapping(node, deep)

    def construct_located_mapping(self, node: yaml.MappingNode) -> Iterator[YamlMapping]:
        data = YamlMapping()
        yield data  # before its contents, so that an alias inside it can refer to it (as PyYAML does)
        data.update(self.construct_mapping(node))
        for key_node, _ in node.value:  # merges are flattened by now; a key's last writing wins, as its value
            key = self.construct_object(key_node)
            if isinstance(key, typing.Hashable):
                data.where[key] = (self.file, key_node.start_mark.line + 1)


_UniqueKeyLoader.add_constructor("tag:yaml.org,2002:map", _UniqueKeyLoader.construct_located_mapping)
# Numbers as YAML 1.2 and JSON write them are floats: 1e-05, 1.0e2, -.5 (JSON writers and people write
# them so). PyYAML follows YAML 1.1, which wants a dot and a signed exponent, and would read them as text.
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?$"),
    list("-+.0123456789"),
)
# Loaded mappings are written back out (a scenario's copy next to its runs): as the plain mappings they are.
yaml.SafeDumper.add_representer(YamlMapping, yaml.SafeDumper.represent_dict)


def _refuse_duplicate_keys(loader: yaml.SafeLoader, node: yaml.MappingNode) -> None:
    """A ConstructorError at the second occurrence of a key of ``node`` (merge keys aside)."""
    first_line: dict[Any, int] = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            seen = key in first_line
        except TypeError:  # an unhashable key: the constructor itself refuses it
            continue
        if seen:
            raise yaml.constructor.ConstructorError(
                problem=f"key {key!r} given twice (first on line {first_line[key]})",
                problem_mark=key_node.start_mark,
            )
        first_line[key] = key_node.start_mark.line + 1


def load_yaml_mapping(path: Path) -> dict[str, Any]:
    """Read a YAML file whose top level is a mapping (an empty file is an empty mapping).

    A key given twice in one mapping is an error, not the last one winning (see _UniqueKeyLoader).
    Every mapping of the result is a :class:`YamlMapping`, so errors about its keys can name their line.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err.strerror or err}") from err
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"{path}: not UTF-8 text (byte {err.start}: {err.reason}): a binary file, or text in "
            "another encoding (save it as UTF-8)"
        ) from None
    loader: _UniqueKeyLoader | None = None
    try:
        loader = _UniqueKeyLoader(text, str(path))  # checks every character first: NUL and the like
        data = loader.get_single_data()
    except yaml.reader.ReaderError as err:
        line = text.count("\n", 0, err.position) + 1
        column = err.position - (text.rfind("\n", 0, err.position) + 1) + 1
        raise ConfigError(
            f"{path}: not valid YAML (line {line}, column {column}): character #x{err.character:04x} "
            "is not allowed (the file may be damaged)"
        ) from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{where}: {getattr(err, 'problem', err)}") from err
    except RecursionError:
        raise ConfigError(f"{path}: nested too deeply to read (lists or mappings hundreds deep)") from None
    except ValueError as err:  # an integer of more digits than Python converts (4300), say
        raise ConfigError(f"{path}: a value cannot be read ({str(err).split(';')[0]})") from None
    finally:
        if loader is not None:
            loader.dispose()
    if data is None:
        return YamlMapping()
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping of keys, got {type(data).__name__}")
    return data


def from_mapping(cls: type[T], data: Mapping[str, Any], *, source: str) -> T:
    """Build ``cls`` from ``data``; missing keys keep their defaults; one ConfigError lists all faults,
    each with its line where ``data`` was read from YAML (:class:`YamlMapping`), then those of the
    result's ``cross_field_problems()`` if it has one."""
    errors: list[str] = []
    value = _build(cls, data, "", errors, source)
    if not errors and (cross_checks := getattr(value, "cross_field_problems", None)) is not None:
        errors = cross_checks()  # keys each fine alone, wrong together
    if errors:
        raise ConfigError("\n".join(f"{source}: {e}" for e in sorted(errors, key=_line_written)))
    return typing.cast(T, value)


_LINE = re.compile(r"\(line (\d+)\)$")


def _line_written(error: str) -> int:
    """The line an error names (`` (line N)`` at its end), for listing them in the file's order; one
    that names none (a key missing from a mapping, a cross-check) comes after them, in its order."""
    found = _LINE.search(error)
    return int(found.group(1)) if found else sys.maxsize


def to_mapping(obj: Any) -> Any:
    """Plain-data form of a config tree (dicts, lists, scalars), suitable for YAML or JSON."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    return obj


def iter_field_docs(tree: Any, prefix: str = "") -> Iterator[FieldDoc]:
    """Every leaf key of the config ``tree`` (an instance) with its documentation, in declaration order."""
    hints = typing.get_type_hints(type(tree))
    for f in dataclasses.fields(tree):
        key = f"{prefix}{f.name}"
        hint = hints[f.name]
        value = getattr(tree, f.name)
        if _is_dataclass_type(hint):
            yield from iter_field_docs(value, key + ".")
            continue
        meta = f.metadata
        yield FieldDoc(key, meta.get("unit", "?"), meta.get("doc", ""), value, _bounds(f, hint))


def _is_dataclass_type(hint: Any) -> bool:
    return isinstance(hint, type) and dataclasses.is_dataclass(hint)


def _bounds(f: dataclasses.Field[Any], hint: Any) -> str:
    if get_origin(hint) is Literal:
        return "one of " + ", ".join(repr(c) for c in get_args(hint))
    lo, hi = f.metadata.get("min"), f.metadata.get("max")
    if lo is None and hi is None:
        return ""
    left = "(" if f.metadata.get("min_exclusive") else "["
    return f"{left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"


def _build(cls: type[Any], data: Any, path: str, errors: list[str], source: str, base: Any = None) -> Any:
    """``base`` (by default ``cls()``) with the keys of the mapping ``data`` at dotted ``path`` set; each
    fault is added to ``errors`` with the line of its key where ``data`` knows it (``source`` is what
    the errors will start with). A nested section starts from its field's default in ``base``, not from
    its class's: ``axes.z`` keeps z's own gains when only its learning rate is given."""
    base = cls() if base is None else base
    if not isinstance(data, Mapping):
        errors.append(f"{path.rstrip('.') or 'top level'}: expected a mapping of keys, got {_describe(data)}")
        return base
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            known = ", ".join(fields)
            errors.append(
                f"{path}{key}: unknown key (known keys here: {known}){where_written(data, key, source)}"
            )
    values: dict[str, Any] = {}
    for name, f in fields.items():
        if name not in data:
            continue
        hint = hints[name]
        key = f"{path}{name}"
        raw = data[name]
        if _is_dataclass_type(hint) and isinstance(raw, Mapping):
            values[name] = _build(hint, raw, key + ".", errors, source, getattr(base, name))
            continue
        faults: list[str] = []
        if _is_dataclass_type(hint):
            faults.append(f"{key}: expected a mapping of keys, got {_describe(raw)}")
        else:
            checked = _check_leaf(f, hint, raw, key, faults)
            problem = f.metadata.get("check")
            if checked is not _INVALID and problem is not None and (what := problem(checked)) is not None:
                faults.append(f"{key}: {checked!r}: {what}")
            elif checked is not _INVALID:
                values[name] = checked
        errors.extend(fault + where_written(data, name, source) for fault in faults)
    return dataclasses.replace(base, **values)


_INVALID = object()


def _check_leaf(f: dataclasses.Field[Any], hint: Any, raw: Any, key: str, errors: list[str]) -> Any:
    if get_origin(hint) is Literal:
        choices = get_args(hint)
        if raw not in choices:
            errors.append(
                f"{key}: expected one of {', '.join(repr(c) for c in choices)}, got {_describe(raw)}"
            )
            return _INVALID
        return raw
    if get_origin(hint) in (types.UnionType, typing.Union) and type(None) in get_args(hint):
        if raw is None:
            return None
        hint = next(a for a in get_args(hint) if a is not type(None))
    if hint is bool:
        if not isinstance(raw, bool):
            errors.append(f"{key}: expected true or false, got {_describe(raw)}")
            return _INVALID
        return raw
    if hint is str:
        if not isinstance(raw, str):
            errors.append(f"{key}: expected a string, got {_describe(raw)}")
            return _INVALID
        return raw
    if hint in (int, float):
        return _check_number(f, hint, raw, key, errors)
    raise TypeError(f"config field {key} has unsupported type {hint!r}")


def as_float(value: float) -> float:
    """``value`` as a float; an integer too large for one is an infinity of its sign (YAML integers have
    no bound, and ``float()`` raises OverflowError on them)."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def is_finite_number(raw: Any) -> bool:
    """An int or float (not a bool) that is finite: also an integer too large for a float is not."""
    return isinstance(raw, int | float) and not isinstance(raw, bool) and math.isfinite(as_float(raw))


def _check_number(f: dataclasses.Field[Any], hint: type, raw: Any, key: str, errors: list[str]) -> Any:
    unit = f.metadata.get("unit", "")
    unit_text = "" if unit in ("", "1") else f" ({unit})"
    is_number = isinstance(raw, (int, float)) and not isinstance(raw, bool)
    if hint is int and not (isinstance(raw, int) and not isinstance(raw, bool)):
        errors.append(f"{key}: expected an integer{unit_text}, got {_describe(raw)}")
        return _INVALID
    if not is_number:
        advice = _float_advice(raw) if isinstance(raw, str) else ""
        errors.append(f"{key}: expected a number{unit_text}, got {_describe(raw)}{advice}")
        return _INVALID
    value = raw if hint is int else as_float(raw)
    if hint is float and not math.isfinite(value):
        errors.append(f"{key}: expected a finite number{unit_text}, got {raw!r}")
        return _INVALID
    lo, hi = f.metadata.get("min"), f.metadata.get("max")
    below = lo is not None and (value <= lo if f.metadata.get("min_exclusive") else value < lo)
    above = hi is not None and value > hi
    if below or above:
        errors.append(f"{key}: {raw!r} is out of range, expected {_bounds(f, hint)}{unit_text}")
        return _INVALID
    return value


def _float_advice(text: str) -> str:
    """Why YAML gave ``text`` (which Python reads as a finite number) as a string: it was quoted (every
    unquoted way of writing a number is read as one, see the loader's float resolver)."""
    try:
        finite = math.isfinite(float(text))
    except ValueError:
        return ""
    if not finite:
        return ""
    return f" (YAML reads {text} as text: write the number without quotes)"


def _describe(raw: Any) -> str:
    if isinstance(raw, Mapping):
        return "a mapping"
    if isinstance(raw, list):
        return "a list"
    if raw is None:
        return "nothing (null)"
    return f"{type(raw).__name__} {raw!r}"


def commented_yaml(tree: Any, header: str = "") -> str:
    """The config ``tree`` as YAML, every key commented with its unit, bounds and meaning."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    _emit(tree, 0, lines)
    return "\n".join(lines) + "\n"


def _emit(tree: Any, indent: int, lines: list[str]) -> None:
    hints = typing.get_type_hints(type(tree))
    pad = "  " * indent
    for f in dataclasses.fields(tree):
        value = getattr(tree, f.name)
        if _is_dataclass_type(hints[f.name]):
            lines.append(f"{pad}{f.name}:  # {f.metadata.get('doc', '')}")
            _emit(value, indent + 1, lines)
            continue
        bounds = _bounds(f, hints[f.name])
        note = f"[{f.metadata['unit']}]" + (f" {bounds}" if bounds else "")
        lines.append(f"{pad}{f.name}: {_yaml_scalar(value)}  # {note} {f.metadata['doc']}")


def _yaml_scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, float):
        text = repr(value)
        mantissa, _, exponent = text.partition("e")
        # YAML 1.1 (PyYAML) reads 1e-08 as text: the mantissa needs a dot (repr signs the exponent).
        return f"{mantissa}.0e{exponent}" if exponent and "." not in mantissa else text
    if isinstance(value, int):
        return str(value)
    return json.dumps(value)


def deep_merge(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> YamlMapping:
    """``base`` with ``overrides`` laid over it, mapping by mapping (plain data, e.g. from YAML). Where
    either was read from YAML, each key of the result keeps the line it was written on."""
    out = YamlMapping(base)
    if isinstance(base, YamlMapping):
        out.where.update(base.where)
    for key, value in overrides.items():
        out.where.pop(key, None)  # written by the overrides now, wherever (or if ever) they say
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    if isinstance(overrides, YamlMapping):
        out.where.update(overrides.where)
    return out
