"""
What ``vbi-twin launch`` checks before it starts a node; its private run directory.

- :func:`check_options`: the numeric options and every output path (``--record``, ``--rrd``,
  ``--crossings``, ``--out``), so that a bad one ends the command with one line and exit code 2
  before any process starts (a node would otherwise fail on it mid-run).
- :func:`make_run_dir`: the launcher's private directory under the temporary directory holds
  the launcher's pid (and the process's start time); the directories of launchers that are
  gone (killed with SIGKILL, which no clean-up survives) are removed at the next start.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import shutil
import tempfile
from typing import Optional

from vbi_twin.core.errors import ConfigError
from vbi_twin.io.outputs import check_output, check_output_dir, OutputPathError

#: Prefix of the launcher's private directories under the temporary directory.
RUN_DIR_PREFIX = 'vbi_twin_launch_'
#: File of a private directory that names its launcher: ``PID START_TIME``.
OWNER_FILE = 'launcher.pid'

#: Options that must be finite and > 0.
POSITIVE = ('rate', 'truck_timeout', 'start_timeout', 'impact_limit', 'stall_timeout',
            'kill_timeout')


def _option(dest: str) -> str:
    return '--' + dest.replace('_', '-')


def check_numbers(args: argparse.Namespace) -> None:
    """
    Check the numeric options of ``launch``.

    Raises
    ------
    ConfigError
        For a value that is NaN, infinite or out of range.

    """
    for dest in POSITIVE:
        value = getattr(args, dest, None)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ConfigError(_option(dest), value, 'a number > 0')
    timeout = getattr(args, 'timeout', None)
    if timeout is not None and not (math.isfinite(timeout) and timeout >= 0):
        raise ConfigError('--timeout', timeout, 'a number of seconds >= 0 (0: none)')
    duration = getattr(args, 'duration', None)
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ConfigError('--duration', duration, 'a number of seconds > 0')
    for dest in ('trucks', 'slots', 'max_axles'):
        value = getattr(args, dest, None)
        if value is not None and value < 1:
            raise ConfigError(_option(dest), value, 'an integer >= 1')


def check_output_file(option: str, path: str, suffix: str = '') -> None:
    """
    Check that the file ``path`` can be created or written (``suffix``: the name's ending).

    The check of :func:`vbi_twin.io.outputs.check_output`, with the option named.

    Raises
    ------
    ConfigError
        For a wrong ending, a directory, a path under a file or an unwritable place.

    """
    if suffix and not Path(path).name.endswith(suffix):
        raise ConfigError(option, path, f'a file name ending in {suffix}')
    try:
        check_output(path)
    except OutputPathError as exc:
        raise ConfigError(option, path, f'a file that can be written ({exc})') from None


def check_options(args: argparse.Namespace) -> None:
    """
    Check the numbers and the output paths of ``launch``, before anything starts.

    Raises
    ------
    ConfigError
        For the first bad option.

    """
    check_numbers(args)
    if getattr(args, 'record', None):
        check_output_file('--record', args.record)
    elif getattr(args, 'record_per_step', False):
        raise ConfigError('--record-per-step', True, 'used with --record FILE.mcap')
    if getattr(args, 'rrd', None):
        check_output_file('--rrd', args.rrd, '.rrd')
    if getattr(args, 'crossings', None):
        check_output_file('--crossings', args.crossings)
    if getattr(args, 'out', None):
        check_output_dir('--out', args.out)
    check_estimator(args)


def check_estimator(args: argparse.Namespace) -> None:
    """
    Check the estimator's options: measurements from one source, parameters, band.

    Raises
    ------
    ConfigError
        For measurements without parameters (or the reverse), both sources, a file that does
        not exist, or a band that is not in (0, 10].

    """
    meas, topic = getattr(args, 'measurements', None), getattr(args, 'measurements_topic', None)
    params = getattr(args, 'estimate_params', None)
    if meas and topic:
        raise ConfigError('--measurements', meas, 'a file or --measurements-topic, not both')
    if (meas or topic) and not params:
        raise ConfigError('--estimate-params', None, 'the configuration keys to estimate from '
                          'the measurements')
    if params and not (meas or topic):
        raise ConfigError('--estimate-params', ' '.join(params), 'used with --measurements '
                          'FILE or --measurements-topic')
    if (meas or topic) and getattr(args, 'traffic_topic', None):
        raise ConfigError('--measurements', meas or topic, 'a run of configured vehicles or '
                          'of a --traffic feed (the estimator needs each crossing\'s vehicles)')
    if meas and not Path(meas).is_file():
        raise ConfigError('--measurements', meas, 'an existing CSV file')
    band = getattr(args, 'estimate_band', 0.3)
    if band is not None and not (math.isfinite(band) and 0 < band <= 10):
        raise ConfigError('--estimate-band', band, 'a fraction in (0, 10]')


def check_measurements(cfg: object, args: argparse.Namespace) -> None:
    """
    Check the estimator's inputs against the configuration: sensors, parameters, the file.

    Raises
    ------
    ConfigError
        For measurements without a ``sensors`` section, a parameter that is not a numeric
        key with a value, or a measurement file that does not read.

    """
    meas, topic = getattr(args, 'measurements', None), getattr(args, 'measurements_topic', None)
    if not (meas or topic):
        return
    if not len(cfg.sensors):
        raise ConfigError('sensors', None, 'a sensors section in the configuration (the '
                          'estimator fits its sensors to the measurements)')
    from vbi_twin.protocol.estimator_track import check_params
    check_params(cfg, args.estimate_params, '--estimate-params')
    if meas:
        from vbi_twin.io.measurements import read_measurements
        read_measurements(meas, cfg.sensors)


def _start_time(pid: int) -> Optional[str]:
    """Start time of process ``pid`` (clock ticks since boot; None: no such process)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    return stat.rsplit(')', 1)[-1].split()[19]


def clean_stale_run_dirs(base: Optional[Path] = None) -> int:
    """
    Remove the private directories of launchers that are gone; return how many.

    Only a directory whose ``launcher.pid`` names a process that no longer runs (or another
    process under a reused pid) is removed.
    """
    base = Path(base or tempfile.gettempdir())
    removed = 0
    for d in base.glob(RUN_DIR_PREFIX + '*'):
        try:
            pid_text, _, started = (d / OWNER_FILE).read_text().strip().partition(' ')
            pid = int(pid_text)
        except (OSError, ValueError):
            continue                     # not ours, or still being made
        if pid == os.getpid() or _start_time(pid) == started:
            continue
        shutil.rmtree(d, ignore_errors=True)
        removed += not d.exists()
    return removed


def make_run_dir(base: Optional[Path] = None) -> Path:
    """Create the launcher's private directory (owned by this process), after the clean-up."""
    clean_stale_run_dirs(base)
    d = Path(tempfile.mkdtemp(prefix=RUN_DIR_PREFIX, dir=str(base) if base else None))
    (d / OWNER_FILE).write_text(f'{os.getpid()} {_start_time(os.getpid()) or ""}\n')
    return d
