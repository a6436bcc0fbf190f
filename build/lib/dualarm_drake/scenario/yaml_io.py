"""Scenario YAML with Drake's tags: a loader that keeps ``!Tag {...}`` mappings (``Tagged``)
and refuses duplicate keys, and its matching dumper."""

from __future__ import annotations

import yaml


class _UniqueKeyLoader(yaml.SafeLoader):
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
    """``yaml.safe_load`` that keeps ``!Tag {...}`` mappings as ``Tagged`` dicts."""
    return yaml.load(text, Loader=_TagLoader)  # noqa: S506 (a SafeLoader subclass)


def yaml_dump_tagged(data, **kwargs) -> str:
    """``yaml.safe_dump`` that writes ``Tagged`` dicts back with their tag."""
    return yaml.dump(data, Dumper=_TagDumper, **kwargs)


yaml_load = yaml_load_tagged
"""Scenario YAML with Drake's tags (``!Uniform``, a dumped CameraConfig's ``!Rpy``)."""


yaml_dump = yaml_dump_tagged
