"""
YAML of config files and ``--set`` values: one number grammar, no repeated keys, UTF-8.

Numbers have one grammar in files and in ``--set`` values (:data:`NUMBER_GRAMMAR`): decimal
digits with an optional sign, fraction and exponent, so ``30``, ``-2.5e-3``, ``1.2e8``,
``1.2E+08``, ``1e6``, ``.5`` and ``5.`` are numbers (an integer when there is neither a point
nor an exponent), as are ``.inf`` and ``.nan`` (refused later as not finite).  YAML 1.1's other
forms are not numbers: ``1_000``, ``0x1f``, ``0o17`` and ``1:30`` stay text (ROS 2's own
parameter parser does not read underscores either), and ``010`` is ten.  A text that is not a
number stays a text, so that a bad value gets its key's own message.  A mapping that repeats a
key is an error naming the key and its line.  Files are UTF-8, with or without a byte-order
mark (which spreadsheet programs and some editors write).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Union

import yaml

from vbi_twin.core.errors import ConfigError
from vbi_twin.core.number_grammar import (  # noqa: F401 - the grammar, here too
    FLOAT_PATTERN, INT_PATTERN, NUMBER_GRAMMAR, to_number)


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A YAML mapping repeats a key (``line`` is 1-based)."""

    def __init__(self, key: Any, line: int) -> None:
        self.key = key
        self.line = line
        super().__init__(None, None, f'duplicate key {key!r} on line {line}')


class _Loader(yaml.SafeLoader):
    """Safe YAML loader with the number grammar and duplicate keys refused."""

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        """Refuse a repeated key, then build the mapping as the safe loader does."""
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key_node, _ in node.value:
                if key_node.tag == 'tag:yaml.org,2002:merge':
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    if key in seen:
                        raise DuplicateKeyError(key, key_node.start_mark.line + 1)
                    seen.add(key)
                except TypeError:
                    pass                   # unhashable: the safe loader names it
        return super().construct_mapping(node, deep=deep)


def _construct_number(loader: _Loader, node: Any) -> Any:
    value = to_number(loader.construct_scalar(node))
    if isinstance(value, str):
        raise yaml.constructor.ConstructorError(None, None, f'{value!r} is not a number',
                                                node.start_mark)
    return value


_Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers
            if tag not in ('tag:yaml.org,2002:int', 'tag:yaml.org,2002:float')]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver('tag:yaml.org,2002:int', INT_PATTERN, list('-+0123456789'))
_Loader.add_implicit_resolver('tag:yaml.org,2002:float', FLOAT_PATTERN, list('-+0123456789.'))
_Loader.add_constructor('tag:yaml.org,2002:int', _construct_number)
_Loader.add_constructor('tag:yaml.org,2002:float', _construct_number)


def load_yaml(text: str) -> Any:
    """
    Parse YAML text with the number grammar; a repeated key raises :class:`DuplicateKeyError`.

    Raises
    ------
    yaml.YAMLError
        For text that is not YAML (``RecursionError`` of a too deeply nested text included).

    """
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except RecursionError:
        raise yaml.YAMLError('nested too deeply') from None


def read_yaml_file(path: Union[str, Path]) -> Any:
    """
    Parse a UTF-8 YAML file (a byte-order mark is skipped) with the number grammar.

    Raises
    ------
    ConfigError
        For a missing, unreadable, non-UTF-8 or unparsable file, or a repeated key (named with
        its line).

    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError('--config', str(path), 'an existing YAML file')
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError('--config', str(path), f'a readable file ({exc.strerror})') from None
    try:
        text = raw.decode('utf-8-sig')
    except UnicodeDecodeError as exc:
        raise ConfigError(str(path), f'byte 0x{raw[exc.start]:02x} at offset {exc.start}',
                          'a UTF-8 text file') from None
    try:
        return load_yaml(text)
    except DuplicateKeyError as exc:
        raise ConfigError(f'{path}:{exc.line}', exc.key,
                          'each key once in a mapping (this key is repeated)') from None
    except yaml.YAMLError as exc:
        reason = ' '.join(str(exc).split())          # one line
        raise ConfigError(str(path), 'unparsable YAML', f'valid YAML ({reason})') from None
