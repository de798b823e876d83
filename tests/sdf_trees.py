"""Deterministic test trees for the SDF tests (geometry and kernels)."""

from __future__ import annotations

import os
import types
import warnings
from pathlib import Path

import numpy as np

import vesselvtk as vv

# the real trees: $VESSELVTK_DATA, else ../shared/data beside the repository (as conftest.py)
DATA = Path(os.environ.get("VESSELVTK_DATA")
            or Path(__file__).resolve().parents[1].parent / "shared" / "data")
BRAVA = DATA / "brava" / "BH0002.CNG.swc"


def random_tree_arrays(n_nodes=60, seed=0, *, r_root=2.0, step=(1.0, 8.0), r_min=0.2):
    """A random branching tree: each node hangs off a random earlier node."""
    rng = np.random.default_rng(seed)
    pts = np.zeros((n_nodes, 3))
    par = np.full(n_nodes, -1, np.int64)
    rad = np.empty(n_nodes)
    rad[0] = r_root
    for i in range(1, n_nodes):
        p = int(rng.integers(0, i))
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        pts[i] = pts[p] + d * rng.uniform(*step)
        par[i] = p
        rad[i] = max(r_min, rad[p] * rng.uniform(0.6, 1.0))
    return pts, rad, par


def duck_tree(points, radii, parents):
    """A plain namespace with the tree arrays (no validation: allows radii 0)."""
    return types.SimpleNamespace(points=np.asarray(points, float), radii=np.asarray(radii, float),
                                 parents=np.asarray(parents, np.int64))


def make_tree(points, radii, parents):
    """A validated :class:`vesselvtk.VesselTree` (an invalid tree raises TreeError)."""
    return vv.VesselTree(points, radii, parents)


def random_tree(n_nodes=60, seed=0, offset=(0.0, 0.0, 0.0), **kw):
    pts, rad, par = random_tree_arrays(n_nodes, seed, **kw)
    return make_tree(pts + np.asarray(offset, float), rad, par)


def load_swc(path):
    """A real SWC file through the package's reader (its zero-radius warnings silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return vv.read_tree(path)


def liver_fill(points, min_tumour_gap):
    """The sample trees' placement in the liver (vesselvtk.samples): asserts every node is
    inside the liver and at least ``min_tumour_gap`` mm outside every tumour sphere, and
    returns the 99th percentile of the distance from random liver points (5 mm inside, away
    from the tumours) to the nearest node (how well the tree fills the organ)."""
    from scipy.spatial import cKDTree

    from vesselvtk.samples import liver_sdf, tumour_spheres

    assert (liver_sdf(points) < 0).all()
    centres, radii = tumour_spheres()
    d = np.linalg.norm(points[:, None] - centres, axis=-1) - radii
    assert d.min() > min_tumour_gap
    rng = np.random.default_rng(5)
    probe = rng.uniform([-100, -75, -60], [100, 80, 60], size=(20000, 3))
    probe = probe[liver_sdf(probe) < -5]
    inside_tumour = (np.linalg.norm(probe[:, None] - centres, axis=-1) < radii + 5).any(axis=1)
    gap, _ = cKDTree(points).query(probe[~inside_tumour])
    return float(np.percentile(gap, 99))


def assert_deterministic(make, tree):
    """``make(seed=0)`` gives ``tree`` again, to the bit; ``make(seed=1)`` another tree."""
    again = make(seed=0)
    for name in ("points", "radii", "parents"):
        np.testing.assert_array_equal(getattr(tree, name), getattr(again, name), err_msg=name)
    assert not np.array_equal(make(seed=1).points, tree.points)
