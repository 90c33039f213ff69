"""Whole-swarm self-localization and the cell-grid neighbour search behind it."""

from __future__ import annotations

import numpy as np
import pytest

from trustloc.errors import InputError
from trustloc.estimators import estimate
from trustloc.estimators.magd import magd_init, magd_step
from trustloc.mobility import _grid
from trustloc.mobility.neighbors import (
    density_box,
    neighbor_lists,
    neighbors,
    neighbors_bruteforce,
    take_neighbors,
)
from trustloc.models.position import DEFAULT_POSITION
from trustloc.models.ranging import measure_range
from trustloc.sim.swarm import localize_swarm
from trustloc.types import Links


def _same(x, y):
    for u, v in zip(x, y):
        np.testing.assert_array_equal(u, v)


# -- the grid against the k-d tree and brute force, bit for bit --------------------------
@pytest.mark.parametrize("case", ["uniform", "lattice_ties", "queries_elsewhere", "far_map"])
def test_grid_equals_kdtree_exactly(case, rng):
    if case == "uniform":
        q = a = rng.uniform(0, 300, (600, 3))
        r, kw = 50.0, {"exclude_self": True}
    elif case == "lattice_ties":
        # integer lattice: many exactly equal distances and pairs at exactly r
        q = a = rng.integers(0, 15, (500, 3)).astype(float)
        r, kw = 5.0, {"exclude_self": True}
    elif case == "queries_elsewhere":
        a = rng.uniform(0, 200, (400, 3))
        q = rng.uniform(-60, 260, (300, 3))
        r, kw = 30.0, {"max_neighbors": 4}
    else:   # a projected frame: coordinates of 1e6 m
        q = a = rng.uniform(0, 1, (500, 3)) * [2000, 2000, 10] + 1e6
        r, kw = 50.0, {"exclude_self": True}
    g = neighbors(q, a, r, method="grid", threads=2, **kw)
    k = neighbors(q, a, r, method="kdtree", **kw)
    _same(g, k)
    if case != "far_map":
        _same(g, neighbors_bruteforce(q, a, r, **kw))


def test_grid_separates_batched_runs(rng):
    p = rng.uniform(0, 100, (3, 2, 150, 3))    # 6 runs sharing one map region
    q = rng.uniform(0, 100, (3, 2, 40, 3))
    _same(neighbors(p, p, 20.0, exclude_self=True, method="grid"),
          neighbors(p, p, 20.0, exclude_self=True, method="kdtree"))
    _same(neighbors(q, p, 20.0, method="grid"), neighbors(q, p, 20.0, method="kdtree"))


def test_neighbor_lists_are_the_rows_of_neighbors_on_any_threads(rng):
    p = rng.uniform(0, 1, (2000, 3)) * np.array(density_box(2000))
    idx, mask, d = neighbors(p, p, 50.0, exclude_self=True, method="kdtree")
    for method in ("grid", "kdtree"):
        for threads in (1, 3):
            off, cols, dist = neighbor_lists(p, p, 50.0, exclude_self=True, method=method,
                                             threads=threads)
            np.testing.assert_array_equal(np.diff(off), mask.sum(1))
            np.testing.assert_array_equal(cols, idx[mask])
            np.testing.assert_array_equal(dist, d[mask])


def test_sparse_maps_fall_back_to_the_kdtree(rng):
    # two clusters 1e6 m apart: a dense grid would need ~10^8 cells for 200 points
    p = np.concatenate([rng.uniform(0, 100, (100, 3)), rng.uniform(0, 100, (100, 3)) + 1e6])
    z = np.zeros(200, np.int64)
    assert not _grid.grid_fits(400, _grid.grid_shape(p, p, z, z, 1, 50.0)[-1])
    _same(neighbors(p, p, 50.0, exclude_self=True),
          neighbors(p, p, 50.0, exclude_self=True, method="kdtree"))
    with pytest.raises(InputError, match="'method' parameter of neighbors"):
        neighbors(p, p, 50.0, method="octree")


# -- localize_swarm against the plain padded implementation --------------------------------
def _reference_step(pos, rng, solver, state=None):
    """The straightforward step: k-d tree, links padded to the swarm's largest K.

    The link draws follow the UAVs in grid-cell order (``_grid.cell_order``), as
    ``localize_swarm`` documents; everything is returned in the swarm's own order.
    """
    n = pos.shape[0]
    perm = _grid.cell_order(pos, 50.0)
    # the order is a permutation that sorts the points by their 50 m grid cell
    assert np.array_equal(np.sort(perm), np.arange(n))
    sigma_p = DEFAULT_POSITION.sample_sigma((n,), rng)
    broadcast = DEFAULT_POSITION.perturb(pos, sigma_p, rng)
    idx, mask, dist = neighbors(pos[perm], pos[perm], 50.0, exclude_self=True,
                                method="kdtree")
    anchors = take_neighbors(broadcast[perm], idx)
    ranges = np.zeros(mask.shape)
    ranges[mask] = measure_range(dist[mask], rng)
    inv = np.argsort(perm)
    if solver == "gn":
        est = estimate(anchors, ranges, method="gn", mask=mask, threads=1)
        return type(est)(position_m=est.position_m[inv], status=est.status[inv],
                         iterations=est.iterations[inv], cost=est.cost[inv],
                         method=est.method), None
    links = Links.create(anchors, ranges, take_neighbors(sigma_p[perm], idx), mask, idx)
    st = state if state is not None else magd_init(n)
    st = type(st)(**{f: getattr(st, f)[perm] for f in st.__dataclass_fields__})
    est, new = magd_step(st, links, threads=1)
    return (type(est)(position_m=est.position_m[inv], status=est.status[inv],
                      iterations=est.iterations[inv], cost=est.cost[inv], method=est.method),
            type(new)(**{f: getattr(new, f)[inv] for f in new.__dataclass_fields__}))


def test_cell_order_sorts_by_cell(rng):
    p = rng.uniform(0, 300, (500, 3))
    perm = _grid.cell_order(p, 50.0)
    key = [tuple(np.floor((x - p.min(0)) / 50.0).astype(int)) for x in p[perm]]
    assert key == sorted(key)
    assert np.array_equal(np.sort(perm), np.arange(500))
    # points numbered in cell order take the search's no-copy path: same rows as the tree
    q = p[perm]
    for threads in (1, 3):
        _same(neighbor_lists(q, q, 50.0, exclude_self=True, method="grid", threads=threads),
              neighbor_lists(q, q, 50.0, exclude_self=True, method="kdtree"))


@pytest.mark.parametrize("solver", ["gn", "magd"])
def test_localize_swarm_is_bit_identical_to_the_padded_step(solver):
    n = 1500
    pos = np.random.default_rng(7).uniform(0, 1, (n, 3)) * np.array(density_box(n))
    ref, ref_state = _reference_step(pos, np.random.default_rng(11), solver)
    for threads, chunk in ((1, 100_000), (2, 257), (3, 1000)):
        fix = localize_swarm(pos, np.random.default_rng(11), solver=solver, threads=threads,
                             chunk=chunk)
        for f in ("position_m", "status", "iterations", "cost"):
            np.testing.assert_array_equal(getattr(fix.estimate, f), getattr(ref, f), f)
        if solver == "magd":
            np.testing.assert_array_equal(fix.state.alpha, ref_state.alpha)
            np.testing.assert_array_equal(fix.state.position_m, ref_state.position_m)
            # a second step from the chunk-joined state equals one from the reference state
            e2, _ = localize_swarm(pos, np.random.default_rng(12), solver="magd",
                                   state=fix.state, chunk=chunk)[:2]
            r2, _ = _reference_step(pos, np.random.default_rng(12), "magd", ref_state)
            np.testing.assert_array_equal(e2.position_m, r2.position_m)
    assert fix.n_links == int(np.sum(neighbors(pos, pos, 50.0, exclude_self=True)[1]))


def test_localize_swarm_rejects_bad_input(rng):
    pos = rng.uniform(0, 100, (50, 3))
    with pytest.raises(InputError, match="'solver' parameter of localize_swarm"):
        localize_swarm(pos, rng, solver="ls")
    with pytest.raises(InputError, match="'pos_m' parameter of localize_swarm"):
        localize_swarm(pos[None], rng)
    with pytest.raises(InputError, match="'threads' parameter of localize_swarm"):
        localize_swarm(pos, rng, threads=0)
