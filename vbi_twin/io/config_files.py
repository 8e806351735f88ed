"""
Configuration files (ROS 2 params-file YAML) to and from the frozen dataclasses.

File layout (the node key may be ``/**`` or a fully qualified node name)::

    /**:
      ros__parameters:
        deck: {span: 33.0, n_elements: 40, ...}
        slab: {length: 6.0, ...}
        soil: {modulus: 1.0e8, mapping: vesic, ...}
        soil2: {modulus: 5.0e7}        # keys of one side over slab / soil (slab1, slab2,
                                       # soil1, soil2; side 1 first on the road coordinate)
        profile: {kind: flat}
        solver: {dt: 0.001, coupling: staggered, ...}
        vehicles:
          names: [truck]
          truck: {preset: hl93, speed: 27.78, entry_time: 0.0, direction: 1}
          # custom axles as parallel arrays:
          # truck: {preset: sprung_mass, axles: {offset: [0.0], body_mass: [1200.0], ...}}
        sensors:                       # optional virtual sensors (vbi_twin.core.sensors)
          names: [d_mid]
          d_mid: {structure: deck, position: 16.5, quantity: displacement, noise: 1.0e-5}

The flat form (``deck.span``, ``vehicles.truck.axles.body_mass``, ...) is what ROS parameters
hold; :func:`to_params` and :func:`from_params` convert between the two.

Files and ``--set`` values are read by :mod:`vbi_twin.io.params_yaml` (one number grammar,
repeated keys refused, UTF-8 with or without a byte-order mark).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Union

import yaml

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.config_mapping import ALL_SECTIONS, from_dict, to_dict
from vbi_twin.core.config_sensors_mapping import sensor_name
from vbi_twin.core.errors import ConfigError
from vbi_twin.io.params_yaml import DuplicateKeyError, load_yaml, read_yaml_file

PathArg = Optional[Union[str, Path, Sequence[Union[str, Path]]]]


def _unwrap_params(doc: Any, path: str) -> Dict[str, Any]:
    if not isinstance(doc, Mapping):
        raise ConfigError(path, type(doc).__name__, 'a YAML mapping (ROS 2 params file)')
    merged: Dict[str, Any] = {}
    found = False
    for node, body in doc.items():
        if isinstance(body, Mapping) and 'ros__parameters' in body:
            found = True
            params = body['ros__parameters']
            params = {} if params is None else params
            if not isinstance(params, Mapping):
                raise ConfigError(f'{path}: {node}.ros__parameters', params,
                                  'a mapping of parameters')
            _merge(merged, params)
    if not found:
        raise ConfigError(path, list(doc)[:3], "a node key such as '/**' with 'ros__parameters'")
    return merged


def _merge(dst: Dict[str, Any], src: Mapping[str, Any]) -> None:
    for key, value in src.items():
        if isinstance(value, Mapping) and isinstance(dst.get(key), dict):
            _merge(dst[key], value)
        else:
            dst[key] = dict(value) if isinstance(value, Mapping) else value


def parse_value(text: str, key: str = 'value') -> Any:
    """
    Parse a ``--set`` value with YAML rules and the number grammar (numbers, lists, texts).

    Text that is not YAML stays text.

    Raises
    ------
    ConfigError
        For a mapping that repeats a key (named by ``key``).

    """
    try:
        return load_yaml(text)
    except DuplicateKeyError as exc:
        raise ConfigError(key, text, f'each key once (duplicate key {exc.key!r})') from None
    except yaml.YAMLError:
        return text


def _vehicle_names(data: Mapping[str, Any], section: str = 'vehicles') -> List[str]:
    veh = data.get(section)
    names = veh.get('names') if isinstance(veh, Mapping) else None
    if isinstance(names, str):
        return [names]
    return [n for n in names if isinstance(n, str)] if isinstance(names, (list, tuple)) \
        else []


def apply_overrides(data: Dict[str, Any], overrides: Iterable[str]) -> Dict[str, Any]:
    """Apply ``section.key=value`` strings to a nested params mapping (in place; returned)."""
    vehicle_keys = []
    sensor_keys = []
    for item in overrides:
        if '=' not in item:
            raise ConfigError('--set', item, 'KEY=VALUE, e.g. deck.span=30')
        key, text = item.split('=', 1)
        key = key.strip()
        parts = key.split('.')
        if not all(parts):
            raise ConfigError('--set', item, 'KEY=VALUE with a dotted key such as deck.span')
        if parts[0] not in ALL_SECTIONS:
            raise ConfigError(key, text, 'a key in a section: '
                              + ', '.join(sorted(ALL_SECTIONS)))
        if parts[0] == 'vehicles' and len(parts) > 2:
            names = _vehicle_names(data)
            if parts[1].isdigit():
                idx = int(parts[1])
                if idx >= len(names):
                    raise ConfigError(key, text, _which_vehicle(names))
                parts[1] = names[idx]
            vehicle_keys.append((key, text, parts[1]))
        if parts[0] == 'sensors' and len(parts) > 2:
            parts[1] = sensor_name(_vehicle_names(data, 'sensors'), parts[1], key, text)
            sensor_keys.append((key, text, parts[1]))
        node = data
        for p in parts[:-1]:
            nxt = node.get(p)
            if not isinstance(nxt, dict):
                nxt = {}
                node[p] = nxt
            node = nxt
        node[parts[-1]] = parse_value(text, key)
    names = _vehicle_names(data)
    for key, text, name in vehicle_keys:
        if name not in names:
            raise ConfigError(key, text, _which_vehicle(names))
    names = _vehicle_names(data, 'sensors')
    for key, text, name in sensor_keys:
        sensor_name(names, name, key, text, by_index=False)
    return data


def _which_vehicle(names: Sequence[str]) -> str:
    if not names:
        return 'a vehicle listed in vehicles.names (there is none)'
    return (f'a vehicle index in [0, {len(names) - 1}] or the name of a vehicle in '
            f'vehicles.names ({", ".join(names)})')


def load_dict(path: PathArg = None, overrides: Iterable[str] = ()) -> Dict[str, Any]:
    """
    Nested params mapping of one or more files (defaults when None) with overrides.

    Later files win key by key; a file with a ``vehicles`` block replaces the vehicles, one
    with a ``sensors`` block the sensors.
    """
    data = to_dict(VbiConfig())
    paths = [] if path is None else [path] if isinstance(path, (str, Path)) else list(path)
    for path in paths:
        merge_file(data, path)
    return apply_overrides(data, overrides)


def merge_file(data: Dict[str, Any], path: Union[str, Path]) -> Dict[str, Any]:
    """
    Merge the params file ``path`` into the nested mapping ``data`` (in place; returned).

    As a later ``--config`` file: its keys win key by key; a ``vehicles`` block replaces the
    vehicles, a ``sensors`` block the sensors.

    Raises
    ------
    ConfigError
        A file that cannot be read or parsed, or is not a params file.

    """
    params = _unwrap_params(read_yaml_file(path), str(path))
    for block in ('vehicles', 'sensors'):
        if block in params:
            data.pop(block, None)
    _merge(data, params)
    return data


def load_config(path: PathArg = None, overrides: Iterable[str] = ()) -> VbiConfig:
    """
    Load a params file into a validated :class:`VbiConfig`.

    Parameters
    ----------
    path : str, Path or a list of them, optional
        ROS 2 params-file YAML; None starts from the built-in case study.
    overrides : iterable of str
        ``section.key=value`` strings applied after the file (``--set``).

    Raises
    ------
    ConfigError
        Naming the key, the value and what is allowed.

    """
    return from_dict(load_dict(path, overrides))


def to_params(cfg: VbiConfig) -> Dict[str, Any]:
    """
    Flat ``{'deck.span': 33.0, ...}`` parameters of a config (ROS parameter form).

    ``None`` values and empty lists are left out (ROS parameters cannot hold them; both are
    the defaults of their keys).
    """
    flat: Dict[str, Any] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, Mapping):
            for k, v in value.items():
                walk(f'{prefix}.{k}' if prefix else k, v)
        elif value is not None and not (isinstance(value, (list, tuple)) and not value):
            flat[prefix] = value
    walk('', to_dict(cfg))
    return flat


def from_params(flat: Mapping[str, Any]) -> VbiConfig:
    """Inverse of :func:`to_params`."""
    nested: Dict[str, Any] = {}
    for key, value in sorted(flat.items()):
        node = nested
        parts = str(key).split('.')
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(key, value, f'a parameter whose prefix {p!r} is not one too')
        if isinstance(node.get(parts[-1]), dict):
            raise ConfigError(key, value, 'a parameter that is not also a prefix of others')
        node[parts[-1]] = list(value) if isinstance(value, tuple) else value
    return from_dict(nested)


def dump_yaml(cfg: VbiConfig, node: str = '/**') -> str:
    """Params-file YAML text of a config."""
    return yaml.safe_dump({node: {'ros__parameters': to_dict(cfg)}}, sort_keys=False)
