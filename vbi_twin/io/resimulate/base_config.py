"""The base configuration of a what-if replay: stored in the recording, overrides, vehicles."""

from __future__ import annotations

from dataclasses import replace
import logging
import tempfile
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np
import yaml

from vbi_twin.core.config import AxleConfig, VbiConfig, VehicleConfig
from vbi_twin.core.errors import VbiError
from vbi_twin.io.config_files import apply_overrides, from_dict, load_config, to_dict
from vbi_twin.io.mcap_rosbag2 import Recording
from vbi_twin.io.resimulate.recorded import (
    CONFIG_KEY, METADATA_NAME, POSITION_TOL, RecordedVehicle, ResimulateError)

_LOG = logging.getLogger(__name__)


def config_from_text(text: str) -> VbiConfig:
    """
    Parse a params-file YAML text (as :func:`~vbi_twin.io.config_files.dump_yaml` writes).

    Raises
    ------
    ConfigError
        For a bad or incomplete configuration.

    """
    with tempfile.NamedTemporaryFile('w', suffix='.yaml', delete=True) as f:
        f.write(text)
        f.flush()
        return load_config(f.name)


def stored_config(recording: Recording) -> Tuple[Optional[VbiConfig], str]:
    """
    Return the configuration stored in a recording and where it was found (None, '' if none).

    Looks at the rosbag2 metadata ``custom_data[CONFIG_KEY]`` and at an MCAP metadata record
    :data:`METADATA_NAME` (key ``config``).  An unparsable one is logged and ignored.
    """
    candidates = []
    meta = recording.rosbag2_metadata() or {}
    custom = meta.get('custom_data') or {}
    if isinstance(custom, dict) and custom.get(CONFIG_KEY):
        candidates.append((str(custom[CONFIG_KEY]), f'rosbag2 custom_data {CONFIG_KEY}'))
    record = recording.report.metadata.get(METADATA_NAME, {})
    if record.get('config'):
        candidates.append((record['config'], f'MCAP metadata record {METADATA_NAME}'))
    for text, where in candidates:
        try:
            return config_from_text(text), where
        except (VbiError, ValueError, yaml.YAMLError) as exc:
            _LOG.warning('%s: the configuration in the %s cannot be read (%s); ignored',
                         recording.path, where, exc)
    return None, ''


def with_override_strings(cfg: VbiConfig, overrides: Iterable[str]) -> VbiConfig:
    """
    Apply ``--set`` strings (``soil.modulus=1e6``, ``vehicles.0.speed=20``) to a config.

    Raises
    ------
    ConfigError
        For an unknown key or a bad value.

    """
    overrides = list(overrides)
    if not overrides:
        return cfg
    return from_dict(apply_overrides(to_dict(cfg), overrides))


def _fleet_names(cfg: VbiConfig) -> List[str]:
    """Names by which the fleet (and the axle ids) call the configuration's vehicles."""
    n = len(cfg.vehicles)
    return [v.name if v.name != 'truck' or n == 1 else f'truck{i}'
            for i, v in enumerate(cfg.vehicles)]


def vehicle_configs(recorded: Sequence[RecordedVehicle], base: VbiConfig
                    ) -> Tuple[Tuple[VehicleConfig, ...], List[Dict[str, Any]]]:
    """
    Vehicle configurations of the recorded vehicles with the base configuration's axles.

    A configured vehicle whose axle offsets are the recorded ones is kept whole (its vehicle
    model: bodies, hinges, walking beams; its tyres), with the recorded kinematics; one whose
    offsets differ is re-simulated as sprung masses on the recorded offsets (noted).

    Returns the vehicles and, per vehicle, ``{'name', 'parameters_from', 'notes'}``.
    """
    from vbi_twin.core.vehicles import vehicle_axles
    g = base.solver.gravity
    names = _fleet_names(base)
    by_name = {n: v for n, v in zip(names, base.vehicles)}
    by_name.update({v.name: v for v in base.vehicles if v.name not in by_name})
    used: set = set()
    out, info = [], []
    for rv in recorded:
        notes = list(rv.notes)
        n_ax = len(rv.axle_ids)
        cand = by_name.get(rv.name)
        source = f'configuration vehicle {rv.name!r}'
        if cand is not None and len(vehicle_axles(cand)) != n_ax:
            notes.append(f'{rv.name}: the configuration\'s vehicle {rv.name!r} has '
                         f'{len(vehicle_axles(cand))} axles, the recording {n_ax}')
            cand = None
        if cand is None:
            for nm, v in zip(names, base.vehicles):
                if id(v) not in used and len(vehicle_axles(v)) == n_ax:
                    cand = v
                    source = f'configuration vehicle {nm!r} (same number of axles)'
                    notes.append(f'{rv.name}: no vehicle of that name in the configuration; '
                                 f'sprung masses of {nm!r}')
                    break
        if cand is not None:
            used.add(id(cand))
            axles = vehicle_axles(cand)
            same = all(abs(a.offset - o) <= POSITION_TOL for a, o in zip(axles, rv.offsets))
            if same:
                preset, axles_out = cand.preset, cand.axles
                kept = cand             # its vehicle model (bodies, hinges, beams) and tyres
            else:
                kept = VehicleConfig(tyres=cand.tyres)
                if cand.model != 'sprung_mass':
                    notes.append(f'{rv.name}: re-simulated as sprung masses (the '
                                 f'configuration\'s {cand.model} bodies are laid out on its '
                                 'own axle offsets)')
                preset = 'moving_force' if cand.preset == 'moving_force' else 'custom'
                axles_out = tuple(AxleConfig(**{**a.__dict__, 'offset': o})
                                  for a, o in zip(axles, rv.offsets))
                notes.append(f'{rv.name}: recorded axle offsets '
                             f'{", ".join(f"{o:.4g}" for o in rv.offsets)} m (the '
                             'configuration\'s differ)')
            if rv.static_loads is not None:
                want = np.array([a.mass * g for a in axles])
                got = np.array(rv.static_loads)
                if np.max(np.abs(got - want) / np.maximum(np.abs(want), 1.0)) > 1e-6:
                    notes.append(f'{rv.name}: recorded static axle loads '
                                 f'{", ".join(f"{x:.6g}" for x in got)} N differ from the '
                                 f'configuration\'s {", ".join(f"{x:.6g}" for x in want)} N: '
                                 'its sprung-mass parameters are probably not those of the '
                                 'recording')
        else:
            if rv.static_loads is None:
                raise ResimulateError(f'{rv.name}: no vehicle with {n_ax} axles in the '
                                      'configuration and no recorded static loads; give '
                                      '--config with this vehicle')
            preset, kept = 'moving_force', VehicleConfig()
            axles_out = tuple(AxleConfig(offset=o, body_mass=w / g, wheel_mass=0.0,
                                         interaction=False)
                              for o, w in zip(rv.offsets, rv.static_loads))
            source = 'moving forces of the recorded static axle loads'
            notes.append(f'{rv.name}: no vehicle with {n_ax} axles in the configuration; '
                         're-simulated as moving forces of its recorded static loads')
        gap = rv.start_gap(base.corridor_length)
        if gap < -POSITION_TOL:
            raise ResimulateError(f'{rv.name}: it starts {-gap:.3f} m inside the corridor '
                                  '(a vehicle starts on the road before it)')
        out.append(replace(kept, preset=preset, speed=rv.speed, entry_time=rv.entry_time,
                           direction=rv.direction, start_gap=max(gap, 0.0), axles=axles_out,
                           name=rv.name))
        info.append({'name': rv.name, 'parameters_from': source, 'notes': notes})
    return tuple(out), info
