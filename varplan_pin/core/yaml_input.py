"""YAML read as input: safe tags only, no duplicate keys, bounded depth and size.

PyYAML's ``safe_load`` accepts a mapping with the same key twice (the last
value silently wins), builds nested collections recursively (a file nested a
few thousand levels deep ends in ``RecursionError``) and expands aliases
without limit (the "billion laughs": a few hundred bytes whose value, once
printed or walked, holds billions of items). :func:`load_yaml` refuses all
three with an :class:`~varplan_pin.core.errors.InputError` naming the file and
the line.
"""

from __future__ import annotations

from typing import Any

import yaml

from varplan_pin.core.errors import InputError

#: Deepest nesting of collections accepted; a scene nests about six levels.
MAX_DEPTH = 64
#: Most values (scalars and collections, aliases counted as the value they
#: repeat) a document may hold; shipped scenes hold a few hundred.
MAX_VALUES = 200_000


class _InputLoader(yaml.SafeLoader):
    """``SafeLoader`` with the checks of this module (see there)."""

    def __init__(self, stream: str):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise _Refused(f"nested more than {MAX_DEPTH} levels deep", mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, yaml.Node] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # keys merged in (<<) may be overridden: that is what they are for
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: SafeLoader's own error follows
                    continue
                if first is not None:
                    raise _Refused(
                        f"duplicate key {key!r} (first at line {first.start_mark.line + 1})",
                        key_node.start_mark,
                    )
                seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


class _Refused(yaml.YAMLError):
    def __init__(self, message: str, mark):
        super().__init__(message)
        self.message = message
        self.mark = mark


def _expanded_size(root: yaml.Node) -> int:
    """How many values ``root`` holds with its aliases expanded (capped just above the limit)."""
    sizes: dict[int, int] = {}
    in_progress: set[int] = set()
    # Iterative post-order over the node graph (aliases make it a DAG; shared
    # nodes are sized once). A node met again while its own children are
    # being sized is an alias to itself: a recursive structure.
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        if id(node) in sizes:
            continue
        if not children_done and id(node) in in_progress:
            raise _Refused("an alias refers to a collection containing it", node.start_mark)
        if isinstance(node, yaml.ScalarNode):
            sizes[id(node)] = 1
            continue
        children = (
            [n for pair in node.value for n in pair]
            if isinstance(node, yaml.MappingNode)
            else list(node.value)
        )
        if children_done:
            total = 1 + sum(sizes.get(id(child), 0) for child in children)
            sizes[id(node)] = min(total, MAX_VALUES + 1)
        else:
            in_progress.add(id(node))
            stack.append((node, True))
            stack.extend((child, False) for child in children if id(child) not in sizes)
    return sizes[id(root)]


def load_yaml(text: str, source: str) -> Any:
    """The value of the YAML document ``text`` (read from ``source``).

    Raises:
        InputError: Malformed YAML, a duplicate key, nesting deeper than
            :data:`MAX_DEPTH` or more than :data:`MAX_VALUES` values once
            aliases are expanded; the message names ``source`` and the line.
    """
    loader = None
    try:
        loader = _InputLoader(text)  # its reader refuses unprintable characters already
        node = loader.get_single_node()
        if node is None:
            return None
        size = _expanded_size(node)
        if size > MAX_VALUES:
            raise _Refused(
                f"holds more than {MAX_VALUES} values once its aliases are expanded",
                node.start_mark,
            )
        return loader.construct_document(node)
    except _Refused as exc:
        line = f" at line {exc.mark.line + 1}" if exc.mark is not None else ""
        raise InputError(f"refused YAML{line}: {exc.message}", source=source) from None
    except (yaml.YAMLError, ValueError) as exc:  # ValueError: an integer of 5000 digits
        raise InputError(f"malformed YAML ({exc})", source=source) from None
    except RecursionError:  # a construct nested beyond what the depth check counts
        message = f"refused YAML: nested too deeply (> {MAX_DEPTH})"
        raise InputError(message, source=source) from None
    finally:
        if loader is not None:
            loader.dispose()
