"""FIFO queues of integer ids as linked lists in arrays, for the compiled kernels.

Many queues share one `next_` array (one entry per id: an id is in at most one queue at a
time) and each queue q has a `head[q]` and a `tail[q]` (-1: empty). The transit logic keeps its
waiting passengers in them (`transit.py`: one queue per (stop, alight stop)), the fast mover its
buses waiting to enter a link or to leave a node (`fast.py`). Push and pop are O(1) and allocate
nothing.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def fifo_push(head, tail, next_, q, x):
    """Append id x to the end of queue q."""
    next_[x] = -1
    if tail[q] < 0:
        head[q] = x
    else:
        next_[tail[q]] = x
    tail[q] = x


@njit(cache=True)
def fifo_pop(head, tail, next_, q):
    """Remove and return the id at the front of queue q (which must not be empty)."""
    x = head[q]
    head[q] = next_[x]
    if next_[x] < 0:
        tail[q] = -1
    next_[x] = -1
    return x
