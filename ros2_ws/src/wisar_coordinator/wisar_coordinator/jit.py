"""Compiled loops: numba's ``njit`` with its on-disk cache, wherever the package is installed.

The compiled kernels (:mod:`.planning.sweep_kernel`, :mod:`.contact_kernel`) use
``njit(cache=True)``: the first process on a machine compiles them (a few seconds, see
docs/planners.md, "Re-plan cost") and writes the machine code beside the source, in
``__pycache__``; every later process loads it.  numba falls back to a per-user folder when
the package folder is read-only (an installed package), and fails when neither can be
written.  This module points numba at ``$WISAR_CACHE_DIR/numba`` (the project's cache,
``~/.cache/wisar`` by default) in that case, before numba is imported; a ``NUMBA_CACHE_DIR``
already set is left alone.
"""

from __future__ import annotations

import os
from pathlib import Path


def _writable(folder: Path) -> bool:
    try:
        (folder / '__pycache__').mkdir(exist_ok=True)
    except OSError:
        return False
    return os.access(folder / '__pycache__', os.W_OK)


_HERE = Path(__file__).resolve().parent
if 'NUMBA_CACHE_DIR' not in os.environ and not (_writable(_HERE)
                                                and _writable(_HERE / 'planning')):
    from .isoprob import default_cache_dir

    os.environ['NUMBA_CACHE_DIR'] = str(default_cache_dir() / 'numba')

from numba import njit  # noqa: E402  (after the cache folder is settled)

__all__ = ['njit']
