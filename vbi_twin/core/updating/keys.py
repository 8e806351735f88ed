"""
Parameters of a model update: configuration keys, their values and their scaled form.

A parameter is named by a configuration key in the grammar of ``--set``
(:func:`vbi_twin.io.config_files.apply_overrides`): ``deck.modulus``, ``soil1.winkler``,
``vehicles.<name or index>.speed``, ``vehicles.<name>.axles.<field>.<i>`` (also written
``vehicles.<name>.axles.<i>.<field>``) and one entry of a list key, ``solver.damping_ratios.0``.
Configurations at trial values are built the way ``--set`` builds them (the value put at
its key's place in the nested params mapping, then
:func:`~vbi_twin.core.config_mapping.from_dict`), so a key means one thing everywhere.

The estimator works on scaled parameters ``theta``:

- a key whose values are positive (its lower bound is >= 0) and whose start is > 0 is a
  *log parameter*: ``theta = ln(x / x0)``, so ``x = x0 exp(theta)`` stays positive and a step
  of 0.1 is about 10 % whatever the unit;
- any other key is linear: ``theta = (x - x0) / s`` with the scale ``s = |x0|``, or for a start
  of 0 one hundredth of the key's range (1 when it has none).

``theta = 0`` is the start in both cases.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, replace
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.parameters import Param, param_for
from vbi_twin.core.vehicles import vehicle_axles
from vbi_twin.core.config_mapping import from_dict

_SIDES = ('slab1', 'slab2', 'soil1', 'soil2')
_EXAMPLES = 'e.g. deck.modulus, soil1.winkler, solver.damping_ratios.0'


@dataclass(frozen=True)
class ParamKey:
    """
    One estimated parameter.

    Attributes
    ----------
    name : str
        The key as given (the name in reports).
    path : tuple of str
        Path of the value in the nested params mapping (vehicle names resolved).
    index : int or None
        Entry of a list value (``solver.damping_ratios.0``, an axle field), else None.
    param : Param
        Table entry of the key (unit, bounds).
    initial : float
        Start value (SI unit of the key).
    log : bool
        Whether the key is estimated on the log scale (positive values).
    scale : float
        ``s`` of a linear key (1 for a log key).

    """

    name: str
    path: Tuple[str, ...]
    index: Optional[int]
    param: Param
    initial: float
    log: bool
    scale: float

    @property
    def bounds(self) -> Tuple[float, float]:
        """Return the range of ``theta`` the key allows (its table limits; may be infinite)."""
        lo, hi = self.param.lo, self.param.hi
        if self.log:
            tlo = math.log(lo / self.initial) if lo is not None and lo > 0.0 else -math.inf
            thi = math.log(hi / self.initial) if hi is not None else math.inf
        else:
            tlo = (lo - self.initial) / self.scale if lo is not None else -math.inf
            thi = (hi - self.initial) / self.scale if hi is not None else math.inf
        if self.param.lo_open and math.isfinite(tlo):
            tlo += 1e-9 * max(1.0, abs(tlo))
        if self.param.hi_open and math.isfinite(thi):
            thi -= 1e-9 * max(1.0, abs(thi))
        return tlo, thi

    def value(self, theta: float) -> float:
        """Return the key's SI value at scaled parameter ``theta``."""
        if self.log:
            return self.initial * math.exp(theta)
        return self.initial + self.scale * theta

    def theta_of(self, value: float) -> float:
        """Return the scaled parameter of an SI value (inverse of :meth:`value`)."""
        if self.log:
            return math.log(value / self.initial)
        return (value - self.initial) / self.scale


def _vehicle_name(data: Dict[str, Any], part: str, key: str) -> str:
    veh = data.get('vehicles') or {}
    names = list(veh.get('names') or [])
    if part.isdigit() and int(part) < len(names):
        return names[int(part)]
    if part in names:
        return part
    raise ConfigError(key, part, 'a vehicle index or a name in vehicles.names ('
                      + ', '.join(names) + ')')


def _split(data: Dict[str, Any], key: str) -> Tuple[Tuple[str, ...], Optional[int], str]:
    """Return (path, index, table key) of parameter ``key`` (grammar in the module text)."""
    parts = key.strip().split('.')
    if len(parts) < 2 or not all(parts):
        raise ConfigError('--params', key, 'a dotted configuration key, ' + _EXAMPLES)
    index = None
    if parts[0] == 'vehicles':
        if len(parts) < 3:
            raise ConfigError('--params', key, 'vehicles.<name>.<key>, e.g. vehicles.0.speed')
        parts[1] = _vehicle_name(data, parts[1], key)
        if parts[2] == 'axles':
            if len(parts) == 5 and parts[3].isdigit():         # axles.<i>.<field>
                parts = parts[:3] + [parts[4], parts[3]]
            if len(parts) != 5 or not parts[4].isdigit():
                raise ConfigError('--params', key, 'vehicles.<name>.axles.<field>.<axle '
                                  'index>, e.g. vehicles.0.axles.body_mass.1')
            index = int(parts[4])
            parts = parts[:4]
        flat = '.'.join(parts)
    else:
        if parts[-1].isdigit():
            index = int(parts[-1])
            parts = parts[:-1]
        flat = '.'.join(parts)
    return tuple(parts), index, flat


def _lookup(cfg: VbiConfig, data: Dict[str, Any], path: Tuple[str, ...], key: str) -> Any:
    if path[0] in _SIDES and len(path) == 2:
        section = cfg.slab_of(int(path[0][-1])) if path[0].startswith('slab') \
            else cfg.soil_of(int(path[0][-1]))
        return getattr(section, path[1], None)
    node: Any = data
    for p in path:
        if not isinstance(node, dict) or p not in node:
            raise ConfigError('--params', key, 'a configuration key, ' + _EXAMPLES)
        node = node[p]
    return node


def expand_axles(data: Dict[str, Any], cfg: VbiConfig, name: str) -> None:
    """
    Give vehicle ``name`` of the params mapping ``data`` its axles explicitly (in place).

    A preset vehicle (``hl93``) has no ``axles`` in its mapping; it becomes a ``custom``
    vehicle with the axles the preset gives (tyres included), so that one axle's field can
    be changed while the run stays the same.
    """
    entry = data['vehicles'][name]
    if entry.get('axles'):
        return
    index = list(data['vehicles']['names']).index(name)
    axles = vehicle_axles(cfg.vehicles[index], cfg.solver.tyres)
    names = [f.name for f in dataclasses.fields(axles[0])]
    entry['axles'] = {f: [getattr(a, f) for a in axles] for f in names}
    entry['preset'] = 'custom'
    entry['tyres'] = False


def resolve(cfg: VbiConfig, data: Dict[str, Any], names: Sequence[str]) -> List[ParamKey]:
    """
    Resolve parameter names against a config and its nested params mapping.

    Parameters
    ----------
    cfg : VbiConfig
        The configuration (start values).
    data : dict
        Its nested params mapping (:func:`vbi_twin.core.config_mapping.to_dict`); preset vehicles
        whose axle fields are parameters get their axles (:func:`expand_axles`, in place).
    names : sequence of str
        The parameter keys.

    Raises
    ------
    ConfigError
        For an unknown key, a key that is not a real number (integers, choices, texts), a
        list key without an index or an index out of range, a repeated key, or a start value
        that is unset.

    """
    if not names:
        raise ConfigError('--params', [], 'at least one parameter key, ' + _EXAMPLES)
    if len(set(names)) != len(names):
        raise ConfigError('--params', list(names), 'each parameter once')
    out = []
    for key in names:
        path, index, flat = _split(data, key)
        param = param_for(flat)
        if param is None:
            raise ConfigError('--params', key, 'a configuration key, ' + _EXAMPLES)
        if param.kind not in ('float', 'floats'):
            raise ConfigError('--params', key, 'a key with a real value (this one is '
                              f'{param.kind}: {param.allowed()})')
        if path[0] == 'vehicles' and len(path) == 4:
            expand_axles(data, cfg, path[1])
        value = _lookup(cfg, data, path, key)
        if isinstance(value, (list, tuple)):
            if index is None or index >= len(value):
                raise ConfigError('--params', key, f'an entry {flat}.<i> with i in '
                                  f'[0, {len(value) - 1}]')
            value = value[index]
        elif index is not None:
            raise ConfigError('--params', key, f'{flat} without an index (it is one number)')
        if value is None:
            raise ConfigError('--params', key, f'a key with a start value ({flat} is unset;'
                              ' set it in the config or with --set)')
        value = float(value)
        positive = param.lo is not None and param.lo >= 0.0
        if positive and value > 0.0:
            out.append(ParamKey(key, path, index, param, value, True, 1.0))
        else:
            span = (param.hi - param.lo) if param.lo is not None and param.hi is not None \
                else 100.0
            scale = abs(value) if value != 0.0 else span / 100.0
            out.append(ParamKey(key, path, index, param, value, False, scale))
    return out


def _put(data: Dict[str, Any], key: ParamKey, value: float) -> None:
    """Set ``key`` to ``value`` in the nested mapping ``data`` (one entry of a list key)."""
    node: Any = data
    for p in key.path[:-1]:
        nxt = node.get(p)
        if not isinstance(nxt, dict):
            nxt = node[p] = {}
        node = nxt
    last = key.path[-1]
    if key.index is None:
        node[last] = float(value)
        return
    items = list(node[last]) if isinstance(node[last], (list, tuple)) else [node[last]]
    items[key.index] = float(value)
    node[last] = items


def config_at(data: Dict[str, Any], keys: Sequence[ParamKey],
              theta: Sequence[float]) -> VbiConfig:
    """
    Return the configuration with ``keys`` at scaled values ``theta``.

    ``data`` is the nested params mapping of the start (not changed); the values are put at
    their keys' places (as ``--set`` puts them) and the mapping is validated into a
    :class:`VbiConfig` (:func:`~vbi_twin.core.config_mapping.from_dict`).

    Raises
    ------
    ConfigError
        If a value is outside what the key allows.

    """
    work = copy.deepcopy(data)
    for key, t in zip(keys, theta):
        _put(work, key, key.value(float(t)))
    return from_dict(work)


def values(keys: Sequence[ParamKey], theta: np.ndarray) -> Dict[str, float]:
    """Return ``{name: value}`` at scaled parameters ``theta``."""
    return {k.name: k.value(float(t)) for k, t in zip(keys, theta)}


def same_scaling(key: ParamKey, ref: ParamKey) -> ParamKey:
    """Return ``key`` with the start and scaling of ``ref`` (one theta for all crossings)."""
    return replace(key, initial=ref.initial, log=ref.log, scale=ref.scale)
