"""
Units and allowed values of every parameter, for ``vbi-twin config``.

Both come from the one table :data:`vbi_twin.core.parameters.PARAMETERS`, which also holds the
checks the configuration dataclasses apply.
"""

from __future__ import annotations

from typing import List, Tuple

from vbi_twin.core.config import VbiConfig
from vbi_twin.core.parameters import param_for
from vbi_twin.io.config_files import to_params


def unit_and_allowed(key: str) -> Tuple[str, str]:
    """Return ``(unit, allowed)`` of a flat configuration key (``('-', '')`` if none)."""
    if key == 'vehicles.names':
        return '-', 'list of the vehicle names'
    param = param_for(key)
    return (param.unit, param.allowed()) if param is not None else ('-', '')


def describe(cfg: VbiConfig) -> List[Tuple[str, object, object, str, str]]:
    """Rows ``(key, value, default, unit, allowed)`` of every parameter of ``cfg``."""
    defaults = to_params(VbiConfig())
    rows = []
    for key, value in to_params(cfg).items():
        unit, allowed = unit_and_allowed(key)
        rows.append((key, value, defaults.get(key, ''), unit, allowed))
    return rows
