"""
The way to a Dask cluster of the studies and the fleet runs (``--scheduler ADDRESS``).

:func:`dask_client` connects to the scheduler, waiting :data:`DASK_CONNECT_TIMEOUT_S` at most,
counts its workers and closes the client at the end; a scheduler that cannot be reached is
the caller's error type, with the address and the reason.
"""

from __future__ import annotations

import contextlib
from typing import Any, Callable, Iterator, Tuple

from vbi_twin.core.errors import ConfigError

#: Seconds to wait for a Dask scheduler before giving up.
DASK_CONNECT_TIMEOUT_S = 20.0


@contextlib.contextmanager
def dask_client(address: str, error: Callable[[str], Exception]) -> Iterator[Tuple[Any, int]]:
    """
    Connect to the Dask scheduler at ``address``; yield the client and its number of workers.

    Raises
    ------
    ConfigError
        dask.distributed is not installed.
    Exception
        ``error(text)`` when the scheduler cannot be reached within the timeout.

    """
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - declared in the study extra
        raise ConfigError('--scheduler', address,
                          'dask.distributed installed (pip install -e .[study])') from None
    try:
        client = Client(address, timeout=f'{DASK_CONNECT_TIMEOUT_S}s', set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise error(f'cannot reach the Dask scheduler at {address}: {exc}') from None
    try:
        yield client, max(1, len(client.scheduler_info().get('workers', {})))
    finally:
        client.close()
