"""Open-addressing hash table of the kinodynamic A* node cells, compiled: ``keys`` (cell keys), ``vals``
(node ids) and ``stamps`` (the search that wrote a slot: a new search starts with a new stamp instead
of clearing the arrays). The capacity is a power of two; linear probing."""
from __future__ import annotations

from numba import njit


@njit(cache=True)
def table_find(keys, vals, stamps, stamp, key):
    """Slot of key (value >= 0) or the empty slot where it would go (returned as -(slot) - 1)."""
    mask = keys.shape[0] - 1
    h = (key * 0x9E3779B1) & mask
    while True:
        if stamps[h] != stamp:
            return -h - 1
        if keys[h] == key:
            return h
        h = (h + 1) & mask
