"""The City's cached derived data on a hand-drawn graph and on Bloomington."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse.csgraph import floyd_warshall

from transitnet.data import City


@pytest.fixture
def tiny() -> City:
    r"""
        a --10s-- b --20s-- c --10s-- d --30s-- e        (plus a direct a-c road of 45 s)
         \________45s_______/
    """
    ends = np.array([[0, 1], [1, 2], [0, 2], [2, 3], [3, 4]])
    length = np.array([100.0, 200.0, 450.0, 50.0, 300.0])
    speed = np.array([10.0, 10.0, 10.0, 5.0, 10.0])
    demand = np.zeros((5, 5))
    demand[0, 4], demand[4, 0], demand[1, 3] = 10, 4, 2.5
    return City(name="tiny", node_ids=["a", "b", "c", "d", "e"], xy=np.zeros((5, 2)),
                link_ends=ends, link_length=length, link_speed=speed, demand=demand,
                link_names=["ab", "bc", "ac", "cd", "de"])


def test_tiny_link_times(tiny):
    assert tiny.link_time.tolist() == [10, 20, 45, 10, 30]


def test_tiny_shortest_time_by_hand(tiny):
    inf = np.inf
    expect = np.array([
        [0, 10, 30, 40, 70],
        [10, 0, 20, 30, 60],
        [30, 20, 0, 10, 40],
        [40, 30, 10, 0, 30],
        [70, 60, 40, 30, 0]], dtype=float)
    assert np.array_equal(tiny.shortest_time, expect)
    assert inf not in tiny.shortest_time


def test_tiny_shortest_time_matches_floyd_warshall(tiny):
    dense = np.full((5, 5), np.inf)
    for (u, v), t in zip(tiny.link_ends, tiny.link_time):
        dense[u, v] = dense[v, u] = t
    np.fill_diagonal(dense, 0)
    assert np.allclose(tiny.shortest_time, floyd_warshall(dense, directed=False))


def test_tiny_shortest_path(tiny):
    assert tiny.shortest_path(0, 4) == [0, 1, 2, 3, 4]  # not the direct a-c road
    assert tiny.shortest_path(4, 0) == [4, 3, 2, 1, 0]
    assert tiny.shortest_path(2, 2) == [2]
    assert tiny.shortest_path(0, 2) == [0, 1, 2]


def test_tiny_link_lookup_and_neighbors(tiny):
    m = tiny.link_id_matrix
    assert m.shape == (5, 5) and np.array_equal(m, m.T)
    assert m[0, 1] == 0 and m[2, 1] == 1 and m[2, 0] == 2 and m[3, 2] == 3 and m[4, 3] == 4
    assert m[0, 3] == -1 and m[0, 0] == -1
    assert [nb.tolist() for nb in tiny.neighbors] == [[1, 2], [0, 2], [0, 1, 3], [2, 4], [3]]
    assert tiny.degree.tolist() == [2, 2, 3, 2, 1]
    assert tiny.are_adjacent(0, 2) and tiny.are_adjacent(2, 0) and not tiny.are_adjacent(0, 4)
    de = tiny.directed_edges
    assert de.shape == (2, 10)
    assert set(map(tuple, de.T)) == {(0, 1), (1, 0), (1, 2), (2, 1), (0, 2), (2, 0), (2, 3),
                                     (3, 2), (3, 4), (4, 3)}
    assert tiny.index_of == {"a": 0, "b": 1, "c": 2, "d": 3, "e": 4}
    assert tiny.ids([4, 0]) == ["e", "a"]


def test_tiny_demand_views(tiny):
    assert tiny.od_pairs.tolist() == [[0, 4], [1, 3], [4, 0]]
    assert tiny.od_volume.tolist() == [10, 2.5, 4]
    assert tiny.total_demand == 16.5
    assert tiny.origin_totals.tolist() == [10, 2.5, 0, 0, 4]
    assert tiny.destination_totals.tolist() == [4, 0, 0, 2.5, 10]
    s = tiny.summary()
    assert s["max_origin"] == {"node": "a", "demand": 10.0}
    assert s["max_destination"] == {"node": "e", "demand": 10.0}
    assert (s["nodes"], s["links"], s["od_pairs"], s["routes"]) == (5, 5, 3, 0)


def test_link_time_override():
    city = City(name="t", node_ids=["1", "2", "3"], xy=np.zeros((3, 2)),
                link_ends=np.array([[0, 1], [1, 2]]), link_length=np.array([1.0, 1.0]),
                link_speed=np.array([1.0, 1.0]), demand=np.zeros((3, 3)),
                link_time_override=np.array([60.0, 120.0]))
    assert city.shortest_time[0, 2] == 180.0


def test_disconnected_city_paths():
    city = City(name="t", node_ids=["1", "2", "3"], xy=np.zeros((3, 2)),
                link_ends=np.array([[0, 1]]), link_length=np.array([10.0]),
                link_speed=np.array([1.0]), demand=np.zeros((3, 3)))
    assert np.isinf(city.shortest_time[0, 2])
    with pytest.raises(ValueError, match="no road path"):
        city.shortest_path(0, 2)


def test_bloomington_cached_data_consistent(bloomington):
    c = bloomington
    m = c.link_id_matrix
    n = c.n_nodes
    # link_id_matrix <-> link_ends
    assert np.array_equal(m[c.link_ends[:, 0], c.link_ends[:, 1]], np.arange(c.n_links))
    assert np.array_equal(m, m.T)
    assert (m >= 0).sum() == 2 * c.n_links
    # neighbors <-> link_id_matrix, degree
    for i in range(n):
        assert c.neighbors[i].tolist() == np.flatnonzero(m[i] >= 0).tolist()
    assert c.degree.sum() == 2 * c.n_links
    # shortest times == Floyd-Warshall on the dense link-time matrix
    dense = np.full((n, n), np.inf)
    dense[c.link_ends[:, 0], c.link_ends[:, 1]] = c.link_time
    dense[c.link_ends[:, 1], c.link_ends[:, 0]] = c.link_time
    np.fill_diagonal(dense, 0)
    assert np.allclose(c.shortest_time, floyd_warshall(dense, directed=False))
    # shortest paths are walks whose time is the shortest time
    rng = np.random.default_rng(0)
    for i, j in rng.integers(0, n, size=(50, 2)):
        p = c.shortest_path(int(i), int(j))
        assert p[0] == i and p[-1] == j and len(set(p)) == len(p)
        t = sum(c.link_time[m[a, b]] for a, b in zip(p[:-1], p[1:]))
        assert t == pytest.approx(c.shortest_time[i, j])
