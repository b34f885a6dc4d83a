"""Hostile-input limits of YAML files: size, encoding, and alias expansion, checked before anything is built."""

from __future__ import annotations

from pathlib import Path

import yaml

from hilma.errors import HilmaUserError

# A spec, suite or runner profile is a few KB; reading more than this is a mistake (a log, a checkpoint).
MAX_FILE_BYTES = 1 << 20
# Aliases let a few lines stand for billions of values (a "billion laughs" bomb): PyYAML builds each alias
# once, but the loader walks every value to record its line, and pydantic and hashing walk them again.
# The largest shipped spec expands to ~200 nodes; a limit far above that still fails in milliseconds.
MAX_NODES = 100_000
# Deeper nesting than any spec needs; it keeps the recursive walks well inside Python's recursion limit.
MAX_DEPTH = 100


def read_yaml_text(path: Path) -> str:
    """The file's text, or one line saying why it is not a YAML text a spec can be."""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)  # bounded: a FIFO or /dev/zero must not read forever
    except FileNotFoundError:
        raise HilmaUserError(f"{path}: file not found") from None
    except OSError as exc:
        raise HilmaUserError(f"{path}: cannot read: {exc.strerror}") from None
    if len(data) > MAX_FILE_BYTES:
        raise HilmaUserError(f"{path}: larger than {MAX_FILE_BYTES >> 20} MiB: not a spec file")
    if b"\0" in data:
        raise HilmaUserError(f"{path}: not a UTF-8 YAML text (it holds NUL bytes: a binary file?)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise HilmaUserError(f"{path}: not a UTF-8 YAML text (byte {exc.start} is not UTF-8)") from None


class YamlLimitError(Exception):
    """A YAML text past one of the limits above; `line` is 1-based."""

    def __init__(self, line: int, message: str):
        self.line, self.message = line, message
        super().__init__(message)


def check_expansion(root: yaml.Node) -> None:
    """Fail on a node graph whose aliases would expand past MAX_NODES, on a value that contains itself, and
    on nesting deeper than MAX_DEPTH. Counts are memoized per node, so an alias costs one lookup."""
    counts: dict[int, int] = {}
    open_nodes: set[int] = set()

    def count(node: yaml.Node, depth: int) -> int:
        key = id(node)
        if key in counts:
            return counts[key]
        line = node.start_mark.line + 1
        if key in open_nodes:
            raise YamlLimitError(line, "an alias refers to a value that contains it")
        if depth > MAX_DEPTH:
            raise YamlLimitError(line, f"nested deeper than {MAX_DEPTH} levels")
        open_nodes.add(key)
        n = 1
        if isinstance(node, yaml.SequenceNode):
            n += sum(count(child, depth + 1) for child in node.value)
        elif isinstance(node, yaml.MappingNode):
            n += sum(count(k, depth + 1) + count(v, depth + 1) for k, v in node.value)
        open_nodes.discard(key)
        if n > MAX_NODES:  # the innermost value that is too big: the anchor that makes the bomb
            raise YamlLimitError(line, f"this value expands to more than {MAX_NODES:,} values (aliases of "
                                       "aliases?): not a spec")
        counts[key] = n
        return n

    count(root, 0)


def compose(text: str) -> tuple[yaml.Node | None, yaml.SafeLoader]:
    """Parse `text` into its node graph, nothing built yet, and check it: (None, loader) for a text with no
    document. Raises yaml.YAMLError or YamlLimitError; build values with the returned loader."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
    except RecursionError:  # PyYAML's parser recurses once per nesting level
        raise YamlLimitError(1, f"nested deeper than {MAX_DEPTH} levels") from None
    finally:
        loader.dispose()
    if node is not None:
        check_expansion(node)
    return node, loader
