"""vesselvtk.distributed.build_sdf (issue 15): SDF bricks on a two-worker Dask LocalCluster,
written as OME-Zarr, against the single-machine SkeletonSDF on the same grid."""

from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip("dask")
pytest.importorskip("distributed")
zarr = pytest.importorskip("zarr")

import vesselvtk as vv  # noqa: E402
from vesselvtk.distributed import (BrickError, DistributedSDF, assign_bricks, build_sdf,  # noqa: E402
                                   resolution_spacing, sdf_grid)

SPACING = 1.4  # large_liver_tree(3000) -> a 160 x 116 x 91 grid: 64^3 bricks do not divide it
BRICK = 64


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def tree():
    return vv.samples.large_liver_tree(3000)


@pytest.fixture(scope="module")
def single(tree):
    sdf = vv.SkeletonSDF(tree, spacing=SPACING)
    nx, ny, nz = sdf.dims
    vol = sdf.volume
    return (sdf, np.asarray(vol.point_data["sdf"]).reshape(nz, ny, nx),
            np.asarray(vol.point_data["segment"]).reshape(nz, ny, nx))


@pytest.fixture(scope="module")
def built(tree, client, tmp_path_factory):
    path = tmp_path_factory.mktemp("dist") / "liver.zarr"
    seen = []
    vol = build_sdf(tree, spacing=SPACING, brick=BRICK, store=path, client=client,
                    progress=lambda done, total: seen.append((done, total)))
    return vol, seen


def test_grid_is_skeleton_sdf_grid(tree):
    small = vv.VesselTree([[0, 0, 0], [10, 0, 0], [12, 7, -3]], [2.0, 1.0, 0.5], [-1, 0, 1])
    for t, h in ((small, 0.5), (small, (0.3, 0.4, 0.7)), (tree, 4.0)):
        origin, spacing, dims = sdf_grid(t, h)
        ref = vv.SkeletonSDF(t, spacing=h)
        assert dims == ref.dims
        np.testing.assert_array_equal(origin, ref.origin)
        np.testing.assert_array_equal(spacing, ref.spacing)
    h = resolution_spacing(small, 64)
    assert h == pytest.approx(vv.SkeletonSDF(small, resolution=64).spacing[0], rel=1e-12)


def test_assign_bricks_brute_force(tree):
    origin, h, dims = sdf_grid(tree, 3.0)
    reach = 4.0
    counts, lists = assign_bricks(tree, origin, h, dims, 16, reach)
    a, b, ra, rb, ids = vv.geometry.tree_segments(tree)
    lo = np.minimum(a - ra[:, None], b - rb[:, None])
    hi = np.maximum(a + ra[:, None], b + rb[:, None])
    nb = counts.shape[::-1]
    for key in [(0, 0, 0), (1, 2, 3), (counts.shape[0] - 1, 1, 2), (2, 3, 4)]:
        kz, ky, kx = key
        start = np.array([kx, ky, kz]) * 16
        stop = np.minimum(start + 16, dims) - 1
        blo, bhi = origin + start * h, origin + stop * h
        gap = np.maximum(np.maximum(lo - bhi, blo - hi), 0.0)
        near = np.sqrt((gap ** 2).sum(axis=1)) <= reach
        got = set(lists.get(key, np.zeros(0, int)).tolist())
        assert set(ids[near].tolist()) <= got  # every segment in reach is listed
        # and nothing far (the index rounding may add segments up to one voxel beyond)
        far = np.sqrt((gap ** 2).sum(axis=1)) > reach + 2 * h.max()
        assert not (got & set(ids[far].tolist()))
        assert counts[key] == len(got)
    assert counts.shape == tuple(-(-n // 16) for n in dims[::-1]) and len(nb) == 3


def test_equals_single_machine_bit_for_bit(built, single):
    """The exact mode (the default at this size): every brick with segments is the
    single-machine volume's voxels, sdf and segment, bit for bit; the bricks no band
    reaches are a lower bound."""
    vol, seen = built
    sdf, rs, rg = single
    s = vol.to_dask("sdf").compute()
    g = vol.to_dask("segment").compute()
    assert s.shape == rs.shape == (91, 116, 160)
    assert len(vol.report) == 12 and seen[-1] == (12, 12)
    built_ = [r for r in vol.report if r["kernel"]]
    assert built_
    for r in built_:
        kz, ky, kx = r["key"]
        sl = (slice(kz * BRICK, (kz + 1) * BRICK), slice(ky * BRICK, (ky + 1) * BRICK),
              slice(kx * BRICK, (kx + 1) * BRICK))
        assert np.array_equal(s[sl], rs[sl]), r["key"]
        assert np.array_equal(g[sl], rg[sl]), r["key"]
    for r in vol.report:
        if not r["kernel"]:
            kz, ky, kx = r["key"]
            sl = (slice(kz * BRICK, (kz + 1) * BRICK), slice(ky * BRICK, (ky + 1) * BRICK),
                  slice(kx * BRICK, (kx + 1) * BRICK))
            assert (s[sl] <= rs[sl] + 1e-4).all()


@pytest.fixture(scope="module")
def built_subset(tree, client, tmp_path_factory):
    path = tmp_path_factory.mktemp("dist") / "liver_subset.zarr"
    seen = []
    vol = build_sdf(tree, spacing=SPACING, brick=BRICK, store=path, client=client,
                    exact=False, progress=lambda done, total: seen.append((done, total)))
    return vol, seen


def test_subset_mode_band_and_lower_bound(built_subset, single, tree):
    """exact=False (each task only its segments): the band as the single machine's up to
    the brick origin's float32 rounding, the far field a lower bound."""
    vol, seen = built_subset
    sdf, rs, rg = single
    assert vol.dims == sdf.dims
    np.testing.assert_array_equal(vol.origin, sdf.origin)
    s = vol.to_dask("sdf").compute()
    g = vol.to_dask("segment").compute()
    assert s.shape == rs.shape == (91, 116, 160) and s.dtype == np.float32
    assert not np.isnan(s).any() and (g >= 0).all()
    # 3 x 2 x 2 bricks, the last ones partial; the progress bar saw every one
    assert len(vol.report) == 12 and seen[-1] == (12, 12)
    assert [d for d, _ in seen] == list(range(1, 13))
    band = np.abs(rs) < sdf.band
    # the band: the same lists and equations, only the local-coordinate rounding differs
    assert np.abs(s - rs)[band].max() < 1e-4 * SPACING
    clear = np.abs(rs) > 1e-3
    np.testing.assert_array_equal(np.sign(s[clear]), np.sign(rs[clear]))
    # segments agree in the band except at ties (two edges at the same distance)
    diff = np.argwhere(band & (g != rg))
    assert len(diff) < 0.02 * band.sum()
    pts = sdf.origin + diff[:50, ::-1] * sdf.spacing
    a, b, ra, rb, ids = vv.geometry.tree_segments(tree)
    pos = {int(e): k for k, e in enumerate(ids)}
    for p, (z, y, x) in zip(pts, diff[:50]):
        d1 = vv.geometry.exact_sdf(vv.VesselTree(np.array([a[pos[g[z, y, x]]], b[pos[g[z, y, x]]]]),
                                                 [ra[pos[g[z, y, x]]], rb[pos[g[z, y, x]]]],
                                                 [-1, 0]), p[None])[0][0]
        d2 = vv.geometry.exact_sdf(vv.VesselTree(np.array([a[pos[rg[z, y, x]]], b[pos[rg[z, y, x]]]]),
                                                 [ra[pos[rg[z, y, x]]], rb[pos[rg[z, y, x]]]],
                                                 [-1, 0]), p[None])[0][0]
        assert abs(d1 - d2) < 1e-4
    # the far field: a lower bound of the exact distance (as the single-machine one)
    rng = np.random.default_rng(0)
    idx = rng.choice(s.size, 4000, replace=False)
    zz, yy, xx = np.unravel_index(idx, s.shape)
    exact = sdf.distance(sdf.origin + np.stack([xx, yy, zz], 1) * sdf.spacing)  # exact, 1e-5
    assert (s.ravel()[idx] <= exact + 1e-4).all()
    far = ~band.ravel()[idx]
    ratio = s.ravel()[idx][far] / exact[far]
    ratio_single = rs.ravel()[idx][far] / exact[far]
    # weaker near brick borders (the brick's own border bound), never above the truth
    assert 0.5 * np.median(ratio_single) < np.median(ratio) <= np.median(ratio_single)


def test_store_opens_with_zarr_and_ome_zarr(built):
    vol, _ = built
    root = zarr.open_group(vol.store, mode="r")
    ms = root.attrs["multiscales"][0]
    assert [a["name"] for a in ms["axes"]] == ["z", "y", "x"]
    assert len(ms["datasets"]) == vol.levels >= 2
    assert ms["datasets"][1]["coordinateTransformations"][0]["scale"] == [2 * SPACING] * 3
    assert root["0"].shape == (91, 116, 160) and root["0"].chunks == (BRICK,) * 3
    assert root["1"].shape == (46, 58, 80) and root["1"].chunks == (BRICK // 2,) * 3
    np.testing.assert_array_equal(root["1"][:], root["0"][::2, ::2, ::2])
    np.testing.assert_array_equal(root["labels/segment/1"][:],
                                  root["labels/segment/0"][::2, ::2, ::2])
    ome = pytest.importorskip("ome_zarr")
    from ome_zarr.io import parse_url
    from ome_zarr.reader import Reader

    nodes = list(Reader(parse_url(str(vol.store)))())
    image = nodes[0]
    assert len(image.data) == vol.levels
    assert tuple(image.data[0].shape) == (91, 116, 160)
    np.testing.assert_array_equal(np.asarray(image.data[1][:5, :5, :5]), root["1"][:5, :5, :5])
    labels = [n for n in nodes if "image-label" in n.metadata or "segment" in str(n.zarr)]
    assert labels, [str(n.zarr) for n in nodes]
    assert ome.__version__


def test_region(built):
    vol, _ = built
    full = vol.to_dask().compute()
    img = vol.region((-20.0, 10.0, -5.0, 5.0, 0.0, 14.0))
    nx, ny, nz = img.dimensions
    i0 = np.rint((np.asarray(img.origin) - vol.origin) / vol.spacing).astype(int)
    ref = full[i0[2]:i0[2] + nz, i0[1]:i0[1] + ny, i0[0]:i0[0] + nx]
    np.testing.assert_array_equal(np.asarray(img.point_data["sdf"]).reshape(nz, ny, nx), ref)
    assert np.asarray(img.origin)[0] >= -20.0 and img.bounds[1] <= 10.0 + 1e-9
    assert nx == len(np.arange(np.ceil((-20 - vol.origin[0]) / SPACING),
                               np.floor((10 - vol.origin[0]) / SPACING) + 1))
    with pytest.raises(ValueError, match="invalid bounds"):
        vol.region((1, 0, 0, 1, 0, 1))
    with pytest.raises(ValueError, match="level"):
        vol.to_dask(level=vol.levels)
    # the store reopened from its own metadata reads the same
    again = DistributedSDF.open(vol.store)
    assert (again.dims, again.brick, again.levels) == (vol.dims, vol.brick, vol.levels)
    np.testing.assert_array_equal(again.origin, vol.origin)
    np.testing.assert_array_equal(again.spacing, vol.spacing)
    np.testing.assert_array_equal(np.asarray(again.region((-20.0, 10.0, -5.0, 5.0, 0.0, 14.0))
                                             .point_data["sdf"]), np.asarray(img.point_data["sdf"]))
    with pytest.raises(ValueError, match="not a vesselvtk SDF store"):
        DistributedSDF.open(vol.store + "-missing")


def test_worker_killed_mid_build(built, tree, client, tmp_path):
    vol, _ = built
    killed = []

    def kill_one(done, total):
        if done == 2 and not killed:
            addr = sorted(client.scheduler_info()["workers"])[0]
            killed.append(addr)
            try:
                client.run(os._exit, 1, workers=[addr], wait=False)
            except Exception:  # noqa: BLE001 - the worker dies under the call
                pass

    again = build_sdf(tree, spacing=SPACING, brick=BRICK, store=tmp_path / "again.zarr",
                      client=client, progress=kill_one)
    assert killed
    np.testing.assert_array_equal(again.to_dask().compute(), vol.to_dask().compute())
    ga, gb = again.to_dask("segment").compute(), vol.to_dask("segment").compute()
    np.testing.assert_array_equal(ga, gb)  # ties go to the lower edge id in every build


def test_empty_brick_without_kernel(client, tmp_path):
    # an L: along x, then up z; the brick at (x far, z high) holds no surface
    pts = [[0, 0, 0], [30, 0, 0], [60, 0, 0], [60, 0, 30], [60, 0, 60]]
    t = vv.VesselTree(pts, [1.0] * 5, [-1, 0, 1, 2, 3])
    vol = build_sdf(t, spacing=1.0, brick=32, store=tmp_path / "l.zarr", client=client, halo=0)
    empty = [r for r in vol.report if not r["kernel"]]
    assert empty and all(r["segments"] == 0 for r in empty)
    assert any(r["kernel"] for r in vol.report)
    s = vol.to_dask().compute()
    g = vol.to_dask("segment").compute()
    for r in empty:
        kz, ky, kx = r["key"]
        blk = s[kz * 32:(kz + 1) * 32, ky * 32:(ky + 1) * 32, kx * 32:(kx + 1) * 32]
        zz, yy, xx = np.meshgrid(*(np.arange(n) for n in blk.shape), indexing="ij")
        p = vol.origin + np.stack([xx + kx * 32, yy + ky * 32, zz + kz * 32], -1) * vol.spacing
        exact, _ = vv.exact_sdf(t, p.reshape(-1, 3))
        assert (blk.ravel() <= exact + 1e-5).all()  # a lower bound
        # L + distance to the brick's border: largest in the middle, by half the brick
        assert blk.max() - blk.min() == pytest.approx(15.5 - 0.5, abs=1e-4) or min(blk.shape) < 32
        assert len(np.unique(g[kz * 32:(kz + 1) * 32, ky * 32:(ky + 1) * 32,
                               kx * 32:(kx + 1) * 32])) == 1
    ref = vv.SkeletonSDF(t, spacing=1.0)
    band = np.abs(np.asarray(ref.volume.point_data["sdf"])) < ref.band
    np.testing.assert_allclose(s.ravel()[band], np.asarray(ref.volume.point_data["sdf"])[band],
                               atol=1e-4)


def test_bad_arguments(tree, tmp_path):
    with pytest.raises(BrickError, match="multiple of 16"):
        build_sdf(tree, spacing=1.0, brick=40, store=tmp_path / "x.zarr")
    with pytest.raises(BrickError, match="halo"):
        build_sdf(tree, spacing=1.0, brick=64, halo=-1, store=tmp_path / "x.zarr")
    with pytest.raises(BrickError, match="store"):
        build_sdf(tree, spacing=1.0, brick=64, store=None)
    with pytest.raises(BrickError, match="spacing"):
        build_sdf(tree, spacing=-1.0, brick=64, store=tmp_path / "x.zarr")
    with pytest.raises(BrickError, match="n_workers must be at least 1"):
        build_sdf(tree, spacing=1.0, brick=64, store=tmp_path / "x.zarr", n_workers=0)
    assert not (tmp_path / "x.zarr").exists()


def test_cli_zarr(client, tmp_path, capsys):
    from vesselvtk.cli.main import main

    swc = tmp_path / "t.swc"
    vv.write_tree(vv.samples.large_liver_tree(500), swc)
    out = tmp_path / "t.zarr"
    addr = client.scheduler.address
    assert main(["sdf", str(swc), "-o", str(out), "--spacing", "3.0", "--brick", "32",
                 "--scheduler", addr]) == 0
    assert "bricks of 32" in capsys.readouterr().out
    root = zarr.open_group(str(out), mode="r")
    assert root["0"].shape[2] % 16 == 0 and not np.isnan(root["0"][:]).any()
    assert main(["sdf", str(swc), "-o", str(tmp_path / "t.vti"), "--scheduler", addr]) == 2
    assert main(["sdf", str(swc), "-o", str(tmp_path / "u.zarr"), "--brick", "20",
                 "--scheduler", addr]) == 2
    capsys.readouterr()
    assert main(["sdf", str(swc), "-o", str(tmp_path / "w.zarr"), "--workers", "0"]) == 2
    err = capsys.readouterr().err   # at once: no progress bar, no 30 s wait for workers
    assert "--workers must be at least 1" in err and "sdf bricks" not in err, err
    assert main(["sdf", str(swc), "-o", str(tmp_path / "b.vti"), "--brick", "64"]) == 2
    assert "--brick needs a .zarr output" in capsys.readouterr().err
    assert not (tmp_path / "w.zarr").exists() and not (tmp_path / "b.vti").exists()
