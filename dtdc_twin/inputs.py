"""Reading what a user hands in: files and YAML, guarded so that bad input is one error.

`read_text` reads regular files only (a FIFO, a device or a folder is refused without
blocking), at most a size cap, as UTF-8; `load_yaml` parses YAML with a nesting cap, a cap on
what aliases expand to (an alias bomb is refused before anything walks it) and no duplicate
keys. Both raise `ScenarioError`, whose message is one line naming the source.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml
import yaml.reader
from yaml.composer import ComposerError
from yaml.constructor import ConstructorError

from dtdc_twin.errors import ScenarioError

#: Largest scenario file or characteristic table [bytes].
MAX_FILE_BYTES = 1 << 20
#: Deepest nesting of YAML collections.
MAX_DEPTH = 32
#: Most YAML nodes a document may stand for once its aliases are expanded.
MAX_NODES = 100_000
#: Longest quoted input in an error message [characters].
MAX_QUOTE = 60


def _error(source: str, message: str) -> ScenarioError:
    return ScenarioError(source, "", message)


def quote(value: Any, limit: int = MAX_QUOTE) -> str:
    """`repr(value)`, cut to `limit` characters, for error messages."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def read_text(path: str | Path, source: str | None = None,
              max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of the regular file at `path`, at most `max_bytes` long.

    Opens without blocking (a FIFO is refused, not waited on) and reads at most
    `max_bytes` + 1 bytes (``/dev/zero`` is refused, not read forever)."""
    source = source or str(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise _error(source, f"cannot read file ({exc.strerror or exc})") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file"
            raise _error(source, f"cannot read file ({kind}; allowed: a regular file)")
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(fd, max_bytes + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise _error(source, f"cannot read file ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    if size > max_bytes:
        raise _error(source, f"file too large (allowed: at most {max_bytes:,} bytes)")
    data = b"".join(chunks)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise _error(source, f"not UTF-8 text: byte 0x{data[exc.start]:02x} at line "
                         f"{line} (allowed: UTF-8)") from None


class _GuardedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with a nesting cap and no duplicate keys; numbers as YAML 1.2
    writes them (``1e-3`` is a number, as in YAML 1.2, not the string YAML 1.1 makes it)."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise _Refused(f"nested deeper than {MAX_DEPTH} levels at line "
                               f"{mark.line + 1} (allowed: at most {MAX_DEPTH})")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: set[Any] = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                if isinstance(key, list | dict):
                    continue  # unhashable: SafeConstructor refuses it below
                if key in seen:
                    raise _Refused(f"key {quote(key)} given twice at line "
                                   f"{key_node.start_mark.line + 1} (allowed: each key once)")
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


_GuardedLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


class _Refused(Exception):
    """Raised inside the loader; `load_yaml` turns it into a `ScenarioError`."""


def _expanded_size(node: Any, sizes: dict[int, int]) -> int:
    """How many nodes `node` stands for with its aliases expanded (memoised per node; the
    composer rejects recursive aliases)."""
    known = sizes.get(id(node))
    if known is not None:
        return known
    size = 1
    if isinstance(node, yaml.SequenceNode):
        size += sum(_expanded_size(child, sizes) for child in node.value)
    elif isinstance(node, yaml.MappingNode):
        size += sum(_expanded_size(k, sizes) + _expanded_size(v, sizes) for k, v in node.value)
    sizes[id(node)] = size = min(size, MAX_NODES + 1)
    return size


def load_yaml(text: str, source: str) -> Any:
    """The value of one YAML document, or `ScenarioError` naming `source` (with the line of a
    syntax error)."""
    try:
        loader = _GuardedLoader(text)
    except yaml.reader.ReaderError as exc:  # a character YAML does not take (NUL, …)
        line = text.count("\n", 0, exc.position) + 1
        raise _error(source, f"not valid YAML: character #x{exc.character:04x} at line {line} "
                     "(allowed: printable characters)") from None
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        if _expanded_size(node, {}) > MAX_NODES:
            raise _Refused(f"expands to more than {MAX_NODES:,} values through its aliases "
                           f"(allowed: at most {MAX_NODES:,})")
        return loader.construct_document(node)
    except _Refused as exc:
        raise _error(source, f"not accepted YAML: {exc}") from None
    except (ComposerError, ConstructorError, yaml.YAMLError) as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise _error(source, f"not valid YAML{where}: {' '.join(problem.split())}") \
            from None
    except RecursionError:  # nesting the scanner itself cannot follow (e.g. in a key)
        raise _error(source, f"not accepted YAML: nested too deeply (allowed: at most "
                         f"{MAX_DEPTH} levels)") from None
    finally:
        loader.dispose()
