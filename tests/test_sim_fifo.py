"""The FIFO queues shared by the transit logic (passengers) and the fast mover (buses)."""

from __future__ import annotations

import numpy as np

from transitnet.sim.fifo import fifo_pop, fifo_push


def test_queues_sharing_one_link_array_keep_their_order():
    head = np.full(2, -1, dtype=np.int64)
    tail = np.full(2, -1, dtype=np.int64)
    nxt = np.full(6, -1, dtype=np.int64)
    for q, x in ((0, 3), (1, 5), (0, 1), (0, 4), (1, 0)):
        fifo_push(head, tail, nxt, q, x)
    assert fifo_pop(head, tail, nxt, 0) == 3
    fifo_push(head, tail, nxt, 0, 3)  # an id can come back once it has left
    assert [fifo_pop(head, tail, nxt, 0) for _ in range(3)] == [1, 4, 3]
    assert head[0] == -1 and tail[0] == -1  # empty again
    assert [fifo_pop(head, tail, nxt, 1) for _ in range(2)] == [5, 0]
    assert head[1] == -1 and tail[1] == -1
    assert np.all(nxt == -1)  # no stale links left behind
