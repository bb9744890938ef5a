"""Strict reading of small YAML config files: one clear ConfigError naming file, key and expectation."""

from __future__ import annotations

import math
import re
from collections.abc import Hashable, Iterator, Mapping
from pathlib import Path
from typing import Any

import yaml

from .errors import ConfigError

__all__ = ["Section", "load_mapping"]


class LineMapping(dict[Any, Any]):
    """A mapping read from YAML that remembers the (1-based) line of each of its keys, for errors."""

    def __init__(self) -> None:
        super().__init__()
        self.lines: dict[Any, int] = {}


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's SafeLoader, except that a key given twice in one mapping is an error (PyYAML keeps the
    last one silently), and that every mapping is a :class:`LineMapping`. Keys brought in by a merge
    (``<<: *anchor``) may be overridden."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        first_line: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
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
        return super().construct_mapping(node, deep)

    def construct_line_mapping(self, node: yaml.MappingNode) -> Iterator[LineMapping]:
        data = LineMapping()
        yield data  # before its contents, so that an alias inside it can refer to it (as PyYAML does)
        data.update(self.construct_mapping(node))
        for key_node, _ in node.value:  # merges are flattened by now; a key's last writing wins
            key = self.construct_object(key_node)
            if isinstance(key, Hashable):
                data.lines[key] = key_node.start_mark.line + 1


_UniqueKeyLoader.add_constructor("tag:yaml.org,2002:map", _UniqueKeyLoader.construct_line_mapping)
# Numbers as YAML 1.2 and JSON write them (1e-05, 1.0e2, -.5) are floats; YAML 1.1 would make them text.
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?$"),
    list("-+.0123456789"),
)


def load_mapping(path: Path) -> dict[str, Any]:
    """Parse `path` as a YAML mapping (top level must be a mapping, UTF-8, no key given twice)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.reader.ReaderError as exc:  # NUL and the like: a damaged file
        line = text.count("\n", 0, exc.position) + 1
        raise ConfigError(
            f"{path}: not valid YAML (line {line}): character #x{exc.character:04x} is not allowed"
        ) from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    except RecursionError:
        raise ConfigError(f"{path}: nested too deeply to read (lists or mappings hundreds deep)") from None
    except ValueError as exc:  # an integer of more digits than Python converts (4300), say
        raise ConfigError(f"{path}: a value cannot be read ({str(exc).split(';')[0]})") from None
    if data is None:
        data = LineMapping()
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return data


def _number_in(lo: float, hi: float, unit: str) -> str:
    """``a number in [lo, hi]``, then the unit if there is one."""
    return f"a number in [{lo:g}, {hi:g}] {unit}".rstrip()


class Section:
    """A mapping being consumed key by key; `done()` rejects whatever was not consumed or ignored."""

    def __init__(self, data: Mapping[str, Any], path: Path, prefix: str = "") -> None:
        self.data = dict(data)
        self.lines: Mapping[Any, int] = data.lines if isinstance(data, LineMapping) else {}
        self.path = path
        self.prefix = prefix
        self._seen: set[str] = set()

    def _key(self, key: str) -> str:
        return f"{self.prefix}{key}"

    def error(self, key: str, expectation: str) -> ConfigError:
        line = f" (line {self.lines[key]})" if key in self.lines else ""
        return ConfigError(f"{self.path}: key '{self._key(key)}': {expectation}{line}")

    def has(self, key: str) -> bool:
        return key in self.data

    def ignore(self, *keys: str) -> None:
        self._seen.update(keys)

    def raw(self, key: str, default: Any = None) -> Any:
        self._seen.add(key)
        return self.data.get(key, default)

    def number(self, key: str, default: float | None, lo: float, hi: float, unit: str = "") -> float:
        self._seen.add(key)
        if key not in self.data:
            if default is None:
                raise self.error(key, f"required, {_number_in(lo, hi, unit)}")
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not (lo <= v <= hi and math.isfinite(v)):
            raise self.error(key, f"expected {_number_in(lo, hi, unit)}, got {v!r}")
        return float(v)

    def integer(self, key: str, default: int, lo: int, hi: int) -> int:
        self._seen.add(key)
        if key not in self.data:
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise self.error(key, f"expected an integer in [{lo}, {hi}], got {v!r}")
        return v

    def string(self, key: str, default: str | None, choices: tuple[str, ...] = ()) -> str:
        self._seen.add(key)
        if key not in self.data:
            if default is None:
                raise self.error(key, "required, a string")
            return default
        v = self.data[key]
        if not isinstance(v, str) or (choices and v not in choices):
            want = "one of " + ", ".join(choices) if choices else "a string"
            raise self.error(key, f"expected {want}, got {v!r}")
        return v

    def section(self, key: str) -> Section:
        """A nested mapping (absent or null = empty)."""
        self._seen.add(key)
        v = self.data.get(key)
        if v is None:
            v = {}
        if not isinstance(v, dict):
            raise self.error(key, f"expected a mapping, got {v!r}")
        return Section(v, self.path, self._key(key) + ".")

    def done(self) -> None:
        for key in self.data:
            if key not in self._seen:
                raise self.error(str(key), "unknown key")
