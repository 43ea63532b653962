"""Binary min-heap of the kinodynamic A* open set, compiled: keys ``hf`` (f = g + lambda h) and node
ids ``hi`` in two preallocated arrays, the size kept by the caller (stale entries are skipped by the
search, not removed)."""
from __future__ import annotations

from numba import njit


@njit(cache=True)
def sift_down(hf, hi, k, m):
    """Move heap entry k (keys hf, node ids hi, first m entries) down to restore the min-heap order."""
    while True:
        left = 2 * k + 1
        if left >= m:
            break
        c = left
        if left + 1 < m and hf[left + 1] < hf[left]:
            c = left + 1
        if hf[k] <= hf[c]:
            break
        hf[k], hf[c] = hf[c], hf[k]
        hi[k], hi[c] = hi[c], hi[k]
        k = c


@njit(cache=True)
def heap_push(hf, hi, size, f, node):
    """Insert (f, node) into the heap of ``size`` entries; returns the new size, or -1 when the arrays are full."""
    k = size
    if k >= hf.shape[0]:
        return -1
    hf[k] = f
    hi[k] = node
    while k > 0:
        parent = (k - 1) >> 1
        if hf[parent] <= hf[k]:
            break
        hf[parent], hf[k] = hf[k], hf[parent]
        hi[parent], hi[k] = hi[k], hi[parent]
        k = parent
    return size + 1


@njit(cache=True)
def heap_pop(hf, hi, size):
    """Remove the smallest entry of the heap of ``size`` >= 1 entries; returns (f, node) (the size is now size - 1)."""
    f = hf[0]
    node = hi[0]
    size -= 1
    if size > 0:
        hf[0] = hf[size]
        hi[0] = hi[size]
        sift_down(hf, hi, 0, size)
    return f, node
