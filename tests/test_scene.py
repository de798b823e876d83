"""SDF algebra, carving, composite scene tracing and closest-segment transfer
(vesselvtk.scene, SkeletonSDF.closest_segment) against float64 references."""

from __future__ import annotations

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

import vesselvtk as vv  # noqa: E402
from vesselvtk.camera import Camera  # noqa: E402
from vesselvtk.geometry import sphere_cone_distance, tree_segments  # noqa: E402
from vesselvtk.scene import (CUT_LABEL, ORGAN_LABEL, GridMismatchError, Scene,  # noqa: E402
                             carve, sample_volume, sdf_difference, sdf_intersection,
                             sdf_smooth_union, sdf_union, transfer)
from vesselvtk.samples import sample_path  # noqa: E402


def random_tree(seed, n=12, spread=10.0):
    rng = np.random.default_rng(seed)
    pts = [rng.uniform(-2, 2, 3)]
    parents = [-1]
    for i in range(1, n):
        p = int(rng.integers(0, i))
        pts.append(pts[p] + rng.normal(scale=spread / 3, size=3))
        parents.append(p)
    radii = rng.uniform(0.2, 1.5, n)
    return vv.VesselTree(np.array(pts), radii, parents)


def grid(n=17, h=1.0, o=-8.0):
    return pv.ImageData(dimensions=(n, n, n), spacing=(h, h, h), origin=(o, o, o))


# -- algebra ------------------------------------------------------------------------------

def test_algebra_against_min_max():
    g = grid()
    a = carve.sphere((-1, 0, 0), 4).on_grid(g)
    b = carve.box((-2, 5, -3, 3, -1, 6)).on_grid(g)
    c = carve.sphere((2, 2, 1), 3).on_grid(g)
    va, vb, vc = (np.asarray(x.point_data["sdf"]) for x in (a, b, c))
    before = va.copy()
    u = sdf_union(a, b, c)
    assert np.array_equal(u.point_data["sdf"], np.minimum(np.minimum(va, vb), vc))
    assert np.array_equal(u.point_data["part"], np.argmin(np.stack([va, vb, vc]), 0))
    i = sdf_intersection(a, b)
    assert np.array_equal(i.point_data["sdf"], np.maximum(va, vb))
    d = sdf_difference(a, b)
    assert np.array_equal(d.point_data["sdf"], np.maximum(va, -vb))
    assert np.array_equal(d.point_data["part"], (-vb > va).astype(np.int32))
    s = np.asarray(sdf_smooth_union(a, b, radius=2.0).point_data["sdf"], np.float64)
    m = np.minimum(va, vb)
    assert np.all(s <= m + 1e-6)                       # a lower bound of the union
    far = np.abs(va - vb) >= 2.0
    assert np.allclose(s[far], m[far], atol=1e-5)      # equal to it away from the blend
    eq = np.abs(va - vb) < 0.05
    assert np.allclose((m - s)[eq], 0.5, atol=0.03)     # k/4 below min(a, b) where a = b
    assert np.array_equal(a.point_data["sdf"], before)  # inputs never modified
    assert u is not a and u.dimensions == a.dimensions


def test_algebra_exactness_properties():
    """Difference and intersection are lower bounds of the exact distance; zero sets exact."""
    g = grid(n=25, h=0.5, o=-6.0)
    s1, s2 = carve.sphere((-1, 0, 0), 3), carve.sphere((1.5, 0, 0), 2)
    d = np.asarray(sdf_difference(s1.on_grid(g), s2.on_grid(g)).point_data["sdf"], np.float64)
    p = np.asarray(g.points)
    # exact distance to the carved ball by dense sampling of its boundary
    rng = np.random.default_rng(0)
    u = rng.normal(size=(20000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    b1 = np.array([-1, 0, 0]) + 3 * u
    b2 = np.array([1.5, 0, 0]) + 2 * u
    surf = np.concatenate([b1[s2.distance(b1) >= 0], b2[s1.distance(b2) <= 0]])
    from scipy.spatial import cKDTree
    exact = cKDTree(surf).query(p)[0]
    assert np.all(np.abs(d) <= exact + 0.05)  # never above the truth (sampling slack)


def test_grid_mismatch_is_a_clear_error():
    a = carve.sphere((0, 0, 0), 3).on_grid(grid())
    b = carve.sphere((0, 0, 0), 3).on_grid(grid(n=18))
    c = carve.sphere((0, 0, 0), 3).on_grid(grid(h=1.1))
    with pytest.raises(GridMismatchError, match=r"volume 1 is on another grid: dims \(18, 18, 18\)"):
        sdf_union(a, b)
    with pytest.raises(GridMismatchError, match="spacing"):
        sdf_difference(a, c)
    with pytest.raises(TypeError, match="point data 'sdf'"):
        sdf_union(a, pv.ImageData(dimensions=(17, 17, 17)))
    with pytest.raises(ValueError, match="radius must be positive"):
        sdf_smooth_union(a, a, radius=0)
    with pytest.raises(ValueError, match="min < max"):
        carve.box((1, 0, 0, 1, 0, 1))


def test_carve_offset_of_a_tumour():
    tum = pv.Icosphere(radius=3.0, center=(1, 0, 0), nsub=3)
    shape = carve.offset(tum, 2.0)
    p = np.array([[1, 0, 5.2], [1, 4.8, 0], [-3.9, 0, 0], [5.5, 0, 0]])
    # near the offset surface of a (faceted) sphere of radius 3 grown by 2: |p - c| - 5
    assert np.allclose(shape.distance(p), np.linalg.norm(p - [1, 0, 0], axis=1) - 5.0, atol=0.1)
    assert shape.distance([[1, 0, 0]])[0] < -2.0   # inside: the sign and a lower bound
    vol = shape.on_grid(grid())
    assert np.allclose(sample_volume(vol, p[:2]), [0.2, -0.2], atol=0.1)


# -- closest segment and transfer ---------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_closest_segment_against_brute_force(seed):
    tree = random_tree(seed)
    sdf = vv.SkeletonSDF(tree, resolution=48)
    rng = np.random.default_rng(seed + 10)
    lo, hi = np.array(sdf.bounds[::2]), np.array(sdf.bounds[1::2])
    pts = np.concatenate([rng.uniform(lo, hi, (1500, 3)),
                          rng.uniform(lo - 20, hi + 20, (300, 3))])  # also outside the grid
    ids, d = sdf.closest_segment(pts)
    de, se = vv.exact_sdf(tree, pts)
    assert np.abs(d - de).max() < 5e-5
    _assert_ties(tree, pts, ids, se, de)


def _assert_ties(tree, pts, ids, se, de):
    """Where the ids differ from brute force it is a tie (typically at a node sphere shared
    by two edges): the returned edge is exactly as near, to float32 rounding."""
    a, b, ra, rb, eids = tree_segments(tree)
    diff = np.flatnonzero(ids != se)
    assert len(diff) < 0.5 * len(pts)
    j = np.searchsorted(eids, ids[diff])
    assert np.array_equal(eids[j], ids[diff])
    dk = np.array([float(np.ravel(sphere_cone_distance(pts[k:k + 1], a[i:i + 1], b[i:i + 1],
                                                        ra[i:i + 1], rb[i:i + 1]))[0])
                   for k, i in zip(diff, j)])
    assert np.all(np.abs(dk - de[diff]) < 5e-5)


def test_transfer_on_the_sample_tumour():
    tree = vv.read_tree(sample_path("liver_portal.swc"))
    tum = pv.read(sample_path("tumours.vtp"))
    t0 = tum.threshold((0, 0), scalars="tumour", preference="cell").extract_surface(
        algorithm="dataset_surface")
    before = t0.copy(deep=True)
    out = transfer(t0, tree, values="radius")
    assert out is not t0 and "segment" not in t0.point_data
    assert np.array_equal(t0.points, before.points)
    seg = np.asarray(out.point_data["segment"])
    d = np.asarray(out.point_data["distance"])
    de, se = vv.exact_sdf(tree, np.asarray(t0.points))
    assert np.abs(d - de).max() < 1e-4
    _assert_ties(tree, np.asarray(t0.points, np.float64), seg, se, de)
    r = tree.radii
    par = tree.parents
    assert np.allclose(out.point_data["radius"], 0.5 * (r[seg] + r[par[seg]]))
    # the samples keep tumours at least 4 mm from every centreline: positive distances
    assert d.min() > 0 and len(np.unique(seg)) > 3
    # values per edge (edge_ids order) and per node agree
    per_edge = np.arange(tree.n_edges, dtype=float)
    out2 = transfer(t0, tree, values=per_edge, name="order")
    assert np.array_equal(out2.point_data["order"],
                          np.searchsorted(tree.edge_ids, seg).astype(float))
    with pytest.raises(ValueError, match="one per node"):
        transfer(t0, tree, values=np.zeros(5))
    with pytest.raises(ValueError, match="unknown value 'colour'"):
        transfer(t0, tree, values="colour")


# -- composite scenes ---------------------------------------------------------------------

def _random_scene(seed, res=40):
    rng = np.random.default_rng(seed)
    tree = random_tree(seed, n=6, spread=6.0)
    c = np.asarray(tree.points).mean(0)
    organ = pv.Icosphere(radius=float(rng.uniform(5, 8)), center=c + rng.normal(size=3), nsub=3)
    cut = carve.sphere(c + rng.normal(scale=3, size=3), float(rng.uniform(3, 6)))
    parts = [pv.Icosphere(radius=1.5, center=c + rng.normal(scale=4, size=3), nsub=2)]
    return Scene(tree, organ=organ, carve=cut, parts=parts, resolution=res)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_composite_trace_matches_marching_the_exact_composed_field(seed):
    scene = _random_scene(seed)
    cam = scene.default_camera((40, 40), azimuth=40.0 * seed + 10, elevation=25)
    g = scene.trace(cam, size=(40, 40))
    tk = np.asarray(g.point_data["t"], np.float64)
    sk = np.asarray(g.point_data["segment"])
    tr, sr = scene.trace_reference(cam, size=(40, 40))
    hk, hr = np.isfinite(tk), np.isfinite(tr)
    assert hk.sum() > 100
    assert np.mean(hk == hr) >= 0.995          # misses and hits agree (grazing rays aside)
    both = hk & hr
    dt = np.abs(tk[both] - tr[both])
    vox = scene.sdf.voxel_diagonal
    assert np.percentile(dt, 99) < 0.01 * vox and np.median(dt) < 0.002 * vox
    assert np.mean(sk[both] == sr[both]) >= 0.99
    labels = set(np.unique(sk[hk]).tolist())
    assert labels & {ORGAN_LABEL, CUT_LABEL} or len(labels) > 1
    # G-buffer conventions of vv.trace
    assert set(g.point_data.keys()) >= {"depth", "t", "position", "normal", "segment", "mask",
                                        "dmin", "dmin_t", "dmin_position", "contour_dmin",
                                        "contour_t", "contour_position", "steps"}
    assert np.all(g.point_data["depth"][~hk] == 1.0) and np.all(sk[~hk] == -1)
    assert np.all(g.point_data["mask"] == hk)
    pos = np.asarray(g.point_data["position"])[hk]
    assert np.abs(scene.distance(pos)).max() < 2e-3 * vox
    n = np.asarray(g.point_data["normal"])[hk]
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-3)


def test_scene_cut_exposes_the_vessels_and_is_closed():
    """Fig. 11 right: without the carve the organ hides the vessels; with it they show,
    and the zero set of the carved organ is a closed surface."""
    tree = vv.VesselTree([[-8, 0, 0], [0, 0, 0], [8, 0, 0]], [1.5, 1.2, 1.0], [-1, 0, 1])
    organ = pv.Icosphere(radius=6.0, nsub=3)
    cam = Camera(position=(0, 0, 40), focal_point=(0, 0, 0), clipping_range=(1, 100),
                 size=(48, 48))
    solid = Scene(tree, organ=organ, resolution=48)
    cut = Scene(tree, organ=organ, carve=carve.box((-3, 3, -10, 10, 0, 10)), resolution=48)
    gs, gc = solid.trace(cam, (48, 48)), cut.trace(cam, (48, 48))
    ss, sc = np.asarray(gs.point_data["segment"]), np.asarray(gc.point_data["segment"])
    centre = sc.reshape(48, 48)[20:28, 20:28]
    assert np.all(ss.reshape(48, 48)[20:28, 20:28] == ORGAN_LABEL)
    assert (centre >= 0).any() and (sc == CUT_LABEL).any()
    img = cut.organ.copy()
    img.point_data["sdf"] = np.maximum(np.asarray(cut.organ.point_data["sdf"]),
                                       -np.asarray(cut.carve_volume.point_data["sdf"]))
    surf = img.contour([0.0], scalars="sdf")
    assert surf.n_points > 0 and surf.extract_feature_edges(
        boundary_edges=True, feature_edges=False, manifold_edges=False).n_cells == 0


def test_scene_bad_input():
    tree = random_tree(0, n=4)
    with pytest.raises(ValueError, match="carve= needs an organ="):
        Scene(tree, carve=carve.sphere((0, 0, 0), 3))
    sdf = vv.SkeletonSDF(tree, resolution=32)
    with pytest.raises(GridMismatchError):
        Scene(sdf, organ=carve.sphere((0, 0, 0), 3).on_grid(grid()))
    with pytest.raises(vv.MeshError, match="open edges"):
        Scene(sdf, organ=pv.Plane())


# -- the command line ---------------------------------------------------------------------

def test_cli_risk_carve_and_transfer(tmp_path, capsys):
    from vesselvtk.cli.main import main

    swc, tum, liver = (str(sample_path(n)) for n in
                       ("liver_portal.swc", "tumours.vtp", "liver_surface.vtp"))
    png, vtp = tmp_path / "carve.png", tmp_path / "tumour.vtp"
    code = main(["risk", swc, "--surface", tum, "--organ", liver, "--carve", str(png),
                 "--transfer", str(vtp), "--size", "96", "96", "--top", "0"])
    out = capsys.readouterr().out
    assert code == 0 and "wrote" in out and png.stat().st_size > 1000
    import matplotlib.image
    img = matplotlib.image.imread(png)
    assert img.shape[:2] == (96, 96) and img[..., 3].max() > 0.9
    t = pv.read(vtp)
    assert {"segment", "distance", "radius"} <= set(t.point_data.keys())
    assert t.point_data["distance"].min() > 0
    # bad input: a clear message, exit status 2, nothing written
    bad = tmp_path / "bad.png"
    assert main(["risk", swc, "--surface", tum, "--carve", str(bad)]) == 2
    assert "--carve needs --organ" in capsys.readouterr().err and not bad.exists()
    assert main(["risk", swc, "--surface", tum, "--transfer", str(tmp_path / "x.csv")]) == 2
    assert "unsupported suffix" in capsys.readouterr().err
    assert main(["risk", swc, "--surface", tum, "--transfer", tum]) == 2
    capsys.readouterr()
    opened = tmp_path / "open.vtp"
    pv.Plane().save(opened)
    assert main(["risk", swc, "--surface", tum, "--organ", str(opened), "--carve",
                 str(bad)]) == 2
    assert "open edges" in capsys.readouterr().err and not bad.exists()
