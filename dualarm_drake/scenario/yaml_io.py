"""Scenario YAML with Drake's tags: a loader that keeps ``!Tag {...}`` mappings (``Tagged``)
and refuses duplicate keys, and its matching dumper.

Every loader here is bounded while it composes the document, before anything is built from it
(and before Drake's ``yaml_load_typed`` sees the text): nesting deeper than
``MAX_YAML_DEPTH``, more than ``MAX_YAML_NODES`` values with the aliases expanded (an
alias bomb: 300 bytes that expand to a billion values) and a number written with over
``MAX_NUMBER_CHARS`` characters (Python's int parse of 5000 digits is refused, of 4000 slow)
are refused with ``YamlLimitError``, naming the key.
"""

from __future__ import annotations

import re

import yaml

from dualarm_drake.base.reading import MAX_NUMBER_CHARS, MAX_YAML_DEPTH, MAX_YAML_NODES

_NUMBER_LIKE = re.compile(r"[-+]?[0-9._]*[0-9][0-9._]*([eE][-+]?[0-9_]*)?")
"""A plain scalar YAML would read as a number (or that looks like one)."""


class YamlLimitError(yaml.composer.ComposerError):
    """A YAML document nested too deeply or too big once its aliases are expanded."""


class _BoundedLoader(yaml.SafeLoader):
    """yaml.SafeLoader that counts, while composing, the nesting depth and the values the
    document holds with every alias expanded (what a walk of the loaded data, a dump of it
    or Drake's parse of it would visit), and stops at the bounds."""

    def __init__(self, stream) -> None:
        super().__init__(stream)
        self._depth = 0
        self._total = 0  # values composed so far, an alias counting as its anchor's size
        self._sizes: dict[yaml.Node, int] = {}  # expanded size of each finished node
        self._keys: list[str] = []  # the mapping keys above the node being composed

    def _check_number(self, event, index) -> None:
        value = event.value
        if (len(value) > MAX_NUMBER_CHARS and event.style is None
                and _NUMBER_LIKE.fullmatch(value)):
            keys = self._keys + ([index.value] if isinstance(index, yaml.ScalarNode) else [])
            field = "".join(f"{k}." for k in keys)[:-1] + ": " if keys else ""
            raise YamlLimitError(None, None, f"{field}a number of {len(value)} characters "
                                 f"(numbers are at most {MAX_NUMBER_CHARS} characters)",
                                 event.start_mark)

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.ScalarEvent):
            self._check_number(event, index)
        if self._depth >= MAX_YAML_DEPTH:
            raise YamlLimitError(None, None, f"nested more than {MAX_YAML_DEPTH} levels deep",
                                 event.start_mark)
        alias = isinstance(event, yaml.AliasEvent)
        start = self._total
        self._depth += 1
        key = isinstance(index, yaml.ScalarNode)
        if key:
            self._keys.append(index.value)
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
            if key:
                self._keys.pop()
        if alias:
            size = self._sizes.get(node)
            if size is None:  # the anchor is still open: the alias is inside it
                raise YamlLimitError(None, None, f"the alias *{event.anchor} is inside its "
                                     "own anchor (a recursive structure)", event.start_mark)
            self._total += size
        else:
            self._total += 1
            self._sizes[node] = self._total - start
        if self._total > MAX_YAML_NODES:
            raise YamlLimitError(None, None, f"holds over {MAX_YAML_NODES} values (aliases "
                                 "counted expanded)", event.start_mark)
        return node


class _UniqueKeyLoader(_BoundedLoader):
    """yaml.SafeLoader that refuses a mapping with the same key twice (PyYAML keeps the
    last silently, so a duplicated block would override the first without a word)."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.setdefault(key, key_node)
            except TypeError:
                continue  # an unhashable key: SafeLoader reports it
            if first is not key_node:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key '{key}' (first at line "
                    f"{first.start_mark.line + 1}, again at line {key_node.start_mark.line + 1})",
                    key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


class Tagged(dict):
    """A YAML mapping with a type tag (``!Uniform {min: 0, max: 1}``), for the key checks that
    run before Drake parses the text."""

    def __init__(self, tag: str, value: dict) -> None:
        super().__init__(value)
        self.tag = tag


class _TagLoader(_UniqueKeyLoader):
    """Keeps Drake's ``!Tag`` mappings and refuses duplicate keys."""


class _TagDumper(yaml.SafeDumper):
    pass


def _construct_tagged(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> Tagged:
    if isinstance(node, yaml.ScalarNode) and node.value == "":
        return Tagged(suffix, {})  # e.g. a dumped ``!Rpy`` with no fields set
    if not isinstance(node, yaml.MappingNode):
        raise yaml.constructor.ConstructorError(
            None, None, f"!{suffix} must be a mapping", node.start_mark)
    return Tagged(suffix, loader.construct_mapping(node, deep=True))


_TagLoader.add_multi_constructor("!", _construct_tagged)


_TagDumper.add_representer(
    Tagged, lambda dumper, data: dumper.represent_mapping("!" + data.tag, dict(data)))


def yaml_load_tagged(text: str):
    """``yaml.safe_load`` that keeps ``!Tag {...}`` mappings as ``Tagged`` dicts (bounded:
    ``YamlLimitError``, a yaml.YAMLError)."""
    return yaml.load(text, Loader=_TagLoader)  # noqa: S506 (a SafeLoader subclass)


def yaml_safe_load(text: str):
    """``yaml.safe_load``, bounded like ``yaml_load_tagged`` (``YamlLimitError``)."""
    return yaml.load(text, Loader=_BoundedLoader)  # noqa: S506 (a SafeLoader subclass)


def yaml_dump_tagged(data, **kwargs) -> str:
    """``yaml.safe_dump`` that writes ``Tagged`` dicts back with their tag."""
    return yaml.dump(data, Dumper=_TagDumper, **kwargs)


yaml_load = yaml_load_tagged
"""Scenario YAML with Drake's tags (``!Uniform``, a dumped CameraConfig's ``!Rpy``)."""


yaml_dump = yaml_dump_tagged
