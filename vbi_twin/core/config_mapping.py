"""
A configuration as the nested mapping of a params file, and back (no file, no YAML).

:func:`to_dict` gives the mapping in the params-file layout (sections ``deck``, ``slab``,
``soil``, the per-side ``slab1`` ... ``soil2``, ``profile``, ``solver``, ``vehicles`` with
``names``, ``sensors``); :func:`from_dict` validates a mapping into a
:class:`~vbi_twin.core.config.VbiConfig`, numbers read with the one grammar
(:mod:`vbi_twin.core.number_grammar`).  Files and ``--set`` values:
:mod:`vbi_twin.io.config_files`.
"""

from __future__ import annotations

from dataclasses import fields, is_dataclass
from typing import Any, Dict, Mapping

from vbi_twin.core.config import (AxleConfig, DeckConfig, ProfileConfig, SlabConfig,
                                  SoilConfig, SolverConfig, VbiConfig, VehicleConfig)
from vbi_twin.core.config_sensors_mapping import sensors_from_dict, sensors_to_dict
from vbi_twin.core.config_sides import SIDE_SECTIONS
from vbi_twin.core.config_structures import settlement_pairs
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.number_grammar import to_number
from vbi_twin.core.parameters import param_for

_SECTIONS = {'deck': DeckConfig, 'slab': SlabConfig, 'soil': SoilConfig,
             'profile': ProfileConfig, 'solver': SolverConfig}
ALL_SECTIONS = (*_SECTIONS, *SIDE_SECTIONS, 'vehicles', 'sensors')
_AXLE_KEYS = tuple(f.name for f in fields(AxleConfig))


def _table_key(where: str, key: str) -> str:
    """Flat table key of field ``key`` of the mapping at ``where``."""
    if where.startswith('vehicles.') and '.axles' in where:
        return f'vehicles.x.axles.{key}'
    if where.startswith('vehicles.'):
        return f'vehicles.x.{key}'
    return f'{where}.{key}'


def _numbers(value: Any) -> Any:
    if isinstance(value, str):
        return to_number(value)
    if isinstance(value, (list, tuple)):
        return tuple(to_number(v) if isinstance(v, str) else v for v in value)
    return value


def _build(cls: type, data: Mapping[str, Any], where: str) -> Any:
    if not isinstance(data, Mapping):
        raise ConfigError(where, data, 'a mapping of keys to values')
    names = {f.name: f for f in fields(cls)}
    kwargs = {}
    for key, value in data.items():
        if key not in names:
            raise ConfigError(f'{where}.{key}', value,
                              'a known key; ' + where + ' has ' + ', '.join(sorted(names)))
        if isinstance(value, list):
            value = tuple(value)
        param = param_for(_table_key(where, key))
        if param is not None and param.numeric:
            value = _numbers(value)      # a quoted number in a file is still a number
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        if exc.key.split('.')[0] != where.split('.')[0]:
            raise ConfigError(f'{where}.{exc.key.split(".", 1)[-1]}', exc.value,
                              exc.allowed) from None
        raise
    except TypeError as exc:
        raise ConfigError(where, data, str(exc)) from None


def _axles(data: Any, where: str) -> tuple:
    if not isinstance(data, Mapping):
        raise ConfigError(where, data, 'a mapping of axle fields to lists')
    for key in data:
        if key not in _AXLE_KEYS:
            raise ConfigError(f'{where}.{key}', data[key],
                              'one of ' + ', '.join(_AXLE_KEYS))
    lists = {k: (list(v) if isinstance(v, (list, tuple)) else [v]) for k, v in data.items()}
    sizes = {len(v) for v in lists.values()}
    if len(sizes) != 1:
        raise ConfigError(where, data, 'lists of equal length (one entry per axle)')
    n = sizes.pop()
    return tuple(_build(AxleConfig, {k: v[i] for k, v in lists.items()}, f'{where}[{i}]')
                 for i in range(n))


def _vehicles(data: Any) -> tuple:
    if not isinstance(data, Mapping):
        raise ConfigError('vehicles', data, "a mapping with 'names' and one entry per name")
    names = data.get('names')
    if isinstance(names, str):
        names = [names]
    if not names or not isinstance(names, (list, tuple)) \
            or not all(isinstance(n, str) and n for n in names):
        raise ConfigError('vehicles.names', names, 'a non-empty list of vehicle names')
    if len(set(names)) != len(names):
        raise ConfigError('vehicles.names', names, 'each vehicle name once')
    out = []
    for name in names:  # entries not listed in names are a library of presets, unused
        if not isinstance(data.get(name), Mapping):
            raise ConfigError(f'vehicles.{name}', data.get(name),
                              'a mapping of vehicle parameters (preset, speed, ...) for the '
                              f'vehicle {name!r} of vehicles.names')
        entry = dict(data[name])
        where = f'vehicles.{name}'
        if 'axles' in entry:
            entry['axles'] = _axles(entry['axles'], where + '.axles')
        entry.setdefault('name', name)
        out.append(_build(VehicleConfig, entry, where))
    return tuple(out)


def from_dict(data: Mapping[str, Any]) -> VbiConfig:
    """Build a :class:`VbiConfig` from the nested mapping of a params file."""
    if not isinstance(data, Mapping):
        raise ConfigError('(top level)', data, 'a mapping')
    kwargs: Dict[str, Any] = {}
    for key, value in data.items():
        if key in _SECTIONS:
            kwargs[key] = _build(_SECTIONS[key], {} if value is None else value, key)
        elif key in SIDE_SECTIONS:
            kwargs[key] = _side(value, key)
        elif key == 'vehicles':
            kwargs[key] = _vehicles(value)
        elif key == 'sensors':
            kwargs[key] = sensors_from_dict(value, _build)
        else:
            raise ConfigError(key, value, 'a section: ' + ', '.join(sorted(ALL_SECTIONS)))
    return VbiConfig(**kwargs)


def _side(data: Any, where: str) -> Dict[str, Any]:
    """Return the keys one side sets (``soil1: {modulus: 5e7}``), numbers read as numbers."""
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(where, data, 'a mapping of keys to values')
    out = {}
    for key, value in data.items():
        if isinstance(value, list):
            value = tuple(value)
        param = param_for(f'{where}.{key}')
        if param is not None and param.numeric:
            value = _numbers(value)
        out[key] = value
    return out


def to_dict(cfg: VbiConfig) -> Dict[str, Any]:
    """Nested mapping of a config, in the params-file layout (inverse of :func:`from_dict`)."""
    out: Dict[str, Any] = {}
    for key in _SECTIONS:
        out[key] = _plain(getattr(cfg, key))
    for key in SIDE_SECTIONS:
        out[key] = {k: _plain(v) for k, v in getattr(cfg, key).items}
    for key in ('soil', 'soil1', 'soil2'):
        if 'settlement_profile' in out[key]:   # pairs as one flat list (a ROS parameter)
            pairs = settlement_pairs('soil.settlement_profile', out[key]['settlement_profile'])
            out[key]['settlement_profile'] = [x for pair in pairs for x in pair]
    veh: Dict[str, Any] = {'names': [v.name for v in cfg.vehicles]}
    if len(set(veh['names'])) != len(veh['names']):
        veh['names'] = [f'{v.name}{i}' for i, v in enumerate(cfg.vehicles)]
    for name, v in zip(veh['names'], cfg.vehicles):
        d = _plain(v)
        d['name'] = name
        axles = d.pop('axles')
        if axles:
            d['axles'] = {k: [a[k] for a in axles] for k in _AXLE_KEYS}
        veh[name] = d
    out['vehicles'] = veh
    out['sensors'] = sensors_to_dict(cfg.sensors)
    return out


def _plain(obj: Any) -> Any:
    if is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, tuple):
        return [_plain(x) for x in obj]
    return obj
