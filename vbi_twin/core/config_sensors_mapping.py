"""
The ``sensors`` section of a params file to and from :class:`~vbi_twin.core.sensors.SensorsConfig`.

Layout (``docs/sensors.md``)::

    sensors:
      names: [d_mid, s1_mid]
      d_mid: {structure: deck, position: 16.5, quantity: displacement}
      s1_mid: {structure: slab1, position: 3.0, quantity: acceleration, noise: 0.01}

Mappings not listed in ``names`` are unused.  The flat ROS parameter form is
``sensors.names``, ``sensors.d_mid.structure``, ... (:func:`vbi_twin.io.config_files.to_params`).
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any, Callable, Dict, Mapping, Sequence

from vbi_twin.core.errors import ConfigError
from vbi_twin.core.sensors import Sensor, SensorsConfig

#: The keys of one sensor's mapping (its name is the mapping's key).
SENSOR_KEYS = tuple(f.name for f in fields(Sensor) if f.name != 'name')
#: The keys every sensor must set.
REQUIRED = ('structure', 'position', 'quantity')

__all__ = ['REQUIRED', 'SENSOR_KEYS', 'sensor_name', 'sensors_from_dict', 'sensors_to_dict']


def sensors_from_dict(data: Any, build: Callable[[type, Mapping[str, Any], str], Any]
                      ) -> SensorsConfig:
    """
    Build the sensors of a ``sensors: {names: [...], NAME: {...}}`` mapping.

    ``build(cls, mapping, where)`` makes one dataclass from a mapping with the numbers of a
    file read as numbers (:mod:`vbi_twin.io.config_files`).

    Raises
    ------
    ConfigError
        Naming ``sensors``, ``sensors.names``, ``sensors.NAME`` or ``sensors.NAME.KEY``.

    """
    if data is None:
        return SensorsConfig()
    if not isinstance(data, Mapping):
        raise ConfigError('sensors', data, "a mapping with 'names' and one entry per name")
    names = data.get('names')
    names = [] if names is None else [names] if isinstance(names, str) else names
    if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) and n for n in names):
        raise ConfigError('sensors.names', names, 'a list of sensor names')
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ConfigError('sensors.names', names, f'each sensor name once ({dup[0]!r} is given '
                          'more than once)')
    out = []
    for name in names:
        entry = data.get(name)
        where = f'sensors.{name}'
        if not isinstance(entry, Mapping):
            raise ConfigError(where, entry, 'a mapping of structure, position, quantity (and '
                              f'noise, rate) for the sensor {name!r} of sensors.names')
        for key in entry:
            if key not in SENSOR_KEYS:
                raise ConfigError(f'{where}.{key}', entry[key], 'a known key; a sensor has '
                                  + ', '.join(SENSOR_KEYS))
        for key in REQUIRED:
            if entry.get(key) is None:
                raise ConfigError(f'{where}.{key}', None, 'a value (structure, position and '
                                  'quantity are required)')
        out.append(build(Sensor, {**entry, 'name': name}, where))
    return SensorsConfig(tuple(out))


def sensors_to_dict(sensors: SensorsConfig) -> Dict[str, Any]:
    """Return the section's mapping (inverse of :func:`sensors_from_dict`)."""
    out: Dict[str, Any] = {'names': list(sensors.names)}
    for s in sensors:
        out[s.name] = {k: getattr(s, k) for k in SENSOR_KEYS}
    return out


def sensor_name(names: Sequence[str], part: str, key: str, text: str,
                by_index: bool = True) -> str:
    """
    Return the sensor a ``--set sensors.PART.k=v`` names: by name, or by index into ``names``.

    With ``by_index`` (while the overrides are applied) a name not in ``names`` is returned
    as it is (a later ``--set sensors.names=...`` may list it); without, it must be listed.

    Raises
    ------
    ConfigError
        Naming ``key``: an index beyond ``names``, or (without ``by_index``) a name not in it.

    """
    if part in names:
        return part
    if by_index and part.isdigit():
        if int(part) < len(names):
            return names[int(part)]
        raise ConfigError(key, text, _which(names))
    if by_index:
        return part
    raise ConfigError(key, text, _which(names))


def _which(names: Sequence[str]) -> str:
    if not names:
        return 'a sensor listed in sensors.names (there is none)'
    return (f'a sensor index in [0, {len(names) - 1}] or the name of a sensor in '
            f'sensors.names ({", ".join(names)})')
