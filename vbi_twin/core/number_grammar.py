"""
The one number grammar of config files, ``--set`` values and the nested params mapping.

Decimal digits with an optional sign, fraction and exponent (``30``, ``-2.5e-3``, ``1.2e8``,
``1.2E+08``, ``1e6``, ``.5``, ``5.``: an integer when there is neither a point nor an
exponent), and ``.inf``, ``.nan``; anything else stays text
(:mod:`vbi_twin.io.params_yaml` reads YAML with it).
"""

from __future__ import annotations

import re
from typing import Union

#: The number grammar of config files and ``--set`` values (decimal only).
NUMBER_GRAMMAR = r'[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?'
INT_PATTERN = re.compile(r'[-+]?[0-9]+\Z')
FLOAT_PATTERN = re.compile(r'(?:[-+]?(?:[0-9]+\.[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?'
                           r'|[-+]?[0-9]+[eE][-+]?[0-9]+'
                           r'|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))\Z')


def to_number(text: str) -> Union[int, float, str]:
    """Return ``text`` as an int or a float if it is a number of the grammar, else unchanged."""
    s = text.strip()
    if INT_PATTERN.match(s):
        return int(s)
    if FLOAT_PATTERN.match(s):
        low = s.lower()
        if low.endswith('.inf'):
            return float('-inf') if low.startswith('-') else float('inf')
        if low == '.nan':
            return float('nan')
        return float(s)
    return text
