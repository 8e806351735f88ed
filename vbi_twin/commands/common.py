"""Arguments shared by the subcommands: ``--config FILE`` (repeatable) and ``--set KEY=VALUE``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from vbi_twin.core.config import VbiConfig
from vbi_twin.io.config_files import load_config, to_dict


def add_config_args(parser: argparse.ArgumentParser) -> None:
    """Add ``--config`` and ``--set`` to a subcommand parser."""
    parser.add_argument('--config', action='append', default=[], metavar='FILE',
                        help='ROS 2 params-file YAML (repeatable; later files win); '
                             'default: the built-in case study')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        dest='overrides',
                        help='override one parameter, e.g. --set slab.length=9 '
                             '--set vehicles.0.speed=33.3 (repeatable)')


def config_from_args(args: argparse.Namespace) -> VbiConfig:
    """Resolve the configuration of a subcommand from its ``--config`` and ``--set``."""
    return load_config(args.config or None, args.overrides)


def _json_default(obj: Any) -> Any:
    if hasattr(obj, 'tolist'):
        return obj.tolist()
    if hasattr(obj, 'item'):
        return obj.item()
    raise TypeError(type(obj).__name__)


def _finite(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout (non-finite floats as null)."""
    sys.stdout.write(json.dumps(_finite(obj), default=_json_default, indent=2) + '\n')


def config_json(cfg: VbiConfig) -> dict:
    """Return the resolved configuration as a JSON-able mapping."""
    return to_dict(cfg)


def error_line(text: str) -> None:
    """Write ``vbi-twin: text`` on stderr."""
    sys.stderr.write(f'vbi-twin: {text}\n')


def open_error(exc: Exception) -> int:
    """Report an error of opening an input recording; return the exit code (2)."""
    if isinstance(exc, (FileNotFoundError, IsADirectoryError, PermissionError)):
        error_line(f'cannot read {exc.filename}: {exc.strerror}')
    else:
        error_line(str(exc))
    return 2
