"""estimate(), stats(), the arrays and the ribbons against pcd_to_ribbons on the bundled bunny."""
import threading

import numpy as np
import pytest

import pcl_ribbons as pr
import tool

STAT_TOLERANCE = 1e-9


def assert_stats_equal(ours, theirs):
    """stats() against the tool's --stats: the "u" and "v" entries and the crossing, to 1e-9."""
    for key in ("u", "v"):
        assert (key in ours) == (key in theirs), key
        if key in theirs:
            assert list(ours[key]) == list(theirs[key])
            for name, value in theirs[key].items():
                assert ours[key][name] == pytest.approx(value, rel=STAT_TOLERANCE,
                                                        abs=STAT_TOLERANCE), (key, name)
    if theirs["uv_abs_cos_mean"] is None:
        assert ours["uv_abs_cos_mean"] is None
    else:
        assert ours["uv_abs_cos_mean"] == pytest.approx(theirs["uv_abs_cos_mean"],
                                                        rel=STAT_TOLERANCE, abs=STAT_TOLERANCE)


REPORT_KEYS = ("points", "valid_points", "duplicate_points", "outliers_removed", "strays",
               "two_layers", "depth_steps", "linear_neighbourhoods", "float_step_over_spacing",
               "input_normals", "lod")


def assert_report_equal(report, stats):
    for key in REPORT_KEYS:
        assert report[key] == pytest.approx(stats[key], rel=STAT_TOLERANCE), key
    assert list(report["origin"]) == stats["origin"]
    for key, value in report["parameters"].items():
        if key == "viewpoint" and value is not None:  # "X,Y,Z" as written: compare the numbers
            assert [float(v) for v in value.split(",")] == \
                [float(v) for v in stats["parameters"][key].split(",")]
        else:
            assert value == stats["parameters"][key], key


def test_stats_and_report_equal_the_tools(bunny, tool_default):
    assert_stats_equal(bunny.stats(), tool_default["stats"])
    assert_report_equal(bunny.report, tool_default["stats"])


def test_options_are_the_tools(bunny_points, tmp_path):
    rib = pr.estimate(bunny_points, k=16, wide_k=24, one_sided_links=True, ribbons="u", seed=7)
    theirs = tool.tool_stats(tmp_path, "-k", 16, "--wide-k", 24, "--one-sided-links",
                             "--ribbons", "u", "--seed", 7)
    assert rib.v_ribbons is None and "v" not in rib.stats()
    assert_stats_equal(rib.stats(), theirs)
    assert_report_equal(rib.report, theirs)


def test_given_normals_and_a_viewpoint_as_the_tools(bunny_points, bunny, tmp_path):
    # The tool reads normals from the file: the same points and normals as an ASCII PLY.
    normals = np.nan_to_num(np.asarray(bunny.normals), nan=0.0).astype(np.float32)
    path = tmp_path / "with_normals.ply"
    with open(path, "w") as f:
        f.write("ply\nformat ascii 1.0\nelement vertex %d\n" % len(bunny_points))
        for name in ("x", "y", "z", "normal_x", "normal_y", "normal_z"):
            f.write(f"property float {name}\n")
        f.write("end_header\n")
        for p, n in zip(bunny_points, normals):
            f.write(" ".join(np.format_float_positional(v, unique=True) for v in (*p, *n)) + "\n")
    read = tool.ascii_ply_points(path)
    assert np.array_equal(read, bunny_points)
    rib = pr.estimate(bunny_points, normals, viewpoint=(0.0, 0.5, 1.0))
    theirs = tool.tool_stats(tmp_path, "--viewpoint", "0,0.5,1", input=path)
    assert_stats_equal(rib.stats(), theirs)
    assert_report_equal(rib.report, theirs)


def write_ply(path, points):
    """Points as a binary PLY of floats or doubles, as the tool reads them."""
    kind = "double" if points.dtype == np.float64 else "float"
    header = ("ply\nformat binary_little_endian 1.0\nelement vertex %d\n" % len(points)
              + "".join(f"property {kind} {a}\n" for a in "xyz") + "end_header\n")
    path.write_bytes(header.encode() + points.astype(points.dtype.newbyteorder("<")).tobytes())


def test_cautions_come_as_warnings_and_in_the_report(bunny_points, tmp_path):
    # The bunny's first 2000 vertices: a patch with strays, as the tool finds them.
    patch = bunny_points[:2000]
    write_ply(tmp_path / "patch.ply", patch)
    theirs = tool.tool_stats(tmp_path, input=tmp_path / "patch.ply")
    with pytest.warns(RuntimeWarning, match="strays") as warned:
        rib = pr.estimate(patch)
    assert theirs["strays"] > 0
    assert_stats_equal(rib.stats(), theirs)
    assert_report_equal(rib.report, theirs)
    assert [str(w.message) for w in warned] == rib.report["cautions"]


def test_float64_far_from_zero_as_a_double_ply(bunny_points, tmp_path):
    # x, y, z as double far from zero: the tool takes them relative to an origin, and so does
    # estimate() for float64 points.
    far = bunny_points.astype(np.float64) + np.array([500000.0, 4000000.0, 20.0])
    path = tmp_path / "far.ply"
    write_ply(path, far)
    rib = pr.estimate(far)
    theirs = tool.tool_stats(tmp_path, input=path)
    assert rib.origin != (0.0, 0.0, 0.0)
    assert_stats_equal(rib.stats(), theirs)
    assert_report_equal(rib.report, theirs)


def test_any_strides_and_float64_near_zero(bunny_points, bunny):
    wide = np.zeros((len(bunny_points), 7), dtype=np.float32)
    wide[:, 1::2] = bunny_points
    strided = wide[:, 1::2]
    assert not strided.flags.c_contiguous
    for points in (strided, np.asfortranarray(bunny_points), bunny_points.astype(np.float64)):
        rib = pr.estimate(points)
        assert rib.origin == (0.0, 0.0, 0.0)
        assert rib.stats() == bunny.stats()
        assert np.array_equal(rib.normals, bunny.normals, equal_nan=True)


def test_arrays_are_views_of_the_librarys_rows(bunny, bunny_points):
    n = len(bunny_points)
    for name, shape, dtype in (("normals", (n, 3), np.float32), ("u", (n, 3), np.float32),
                               ("v", (n, 3), np.float32), ("scale", (n,), np.float32),
                               ("curvature", (n,), np.float32), ("valid", (n,), np.bool_),
                               ("links", (n, 4), np.int32)):
        a, b = getattr(bunny, name), getattr(bunny, name)
        assert a.shape == shape and a.dtype == dtype, name
        assert not a.flags.owndata and not a.flags.writeable, name
        assert a.base is bunny, name
        # Two reads are the same memory: nothing is copied.
        assert a.__array_interface__["data"][0] == b.__array_interface__["data"][0], name
    valid = bunny.valid
    assert np.allclose(np.linalg.norm(bunny.normals[valid], axis=1), 1.0, atol=1e-5)
    assert np.allclose(np.einsum("ij,ij->i", bunny.u[valid], bunny.normals[valid]), 0.0,
                       atol=1e-5)
    assert np.all(bunny.scale[valid] > 0)
    assert np.array_equal(bunny.points, bunny_points)
    # An array outlives the Ribbons it came from.
    normals = pr.estimate(bunny_points[::4]).normals
    assert np.isfinite(normals).any()


def assert_partition(rib, finite):
    """Each set: every row with a frame exactly once, and only finite rows have one."""
    valid_rows = np.flatnonzero(rib.valid)
    assert np.all(finite[valid_rows])
    for ribbons in (rib.u_ribbons, rib.v_ribbons):
        assert all(r.dtype == np.int64 and len(r) > 0 for r in ribbons)
        rows = np.concatenate(ribbons)
        assert len(rows) == len(np.unique(rows)), "a row lies on two ribbons of one set"
        assert np.array_equal(np.sort(rows), valid_rows)


def test_each_set_partitions_the_finite_points(bunny, bunny_points):
    finite = np.isfinite(bunny_points).all(axis=1)
    assert_partition(bunny, finite)
    # The bunny is clean: every finite point has a frame, so each set partitions all of them.
    assert bunny.report["valid_points"] == finite.sum() == bunny.valid.sum()
    # With rows that are not finite, those rows lie on no ribbon.
    holes = bunny_points.copy()
    holes[::50] = np.nan
    holes[7::50, 1] = np.inf
    rib = pr.estimate(holes)
    finite = np.isfinite(holes).all(axis=1)
    assert_partition(rib, finite)
    assert not rib.valid[~finite].any()


def test_ribbons_follow_their_links(bunny):
    links = bunny.links
    for ribbons, columns in ((bunny.u_ribbons, [0, 1]), (bunny.v_ribbons, [2, 3])):
        for r in ribbons[:500]:
            for a, b in zip(r[:-1], r[1:]):
                assert b in links[a, columns] or a in links[b, columns]


def test_results_do_not_depend_on_threads(bunny_points):
    one, two = pr.estimate(bunny_points, threads=1), pr.estimate(bunny_points, threads=2)
    assert one.report["threads"] == 1 and two.report["threads"] == 2
    for name in ("normals", "u", "v", "scale", "curvature", "valid", "links"):
        assert np.array_equal(getattr(one, name), getattr(two, name), equal_nan=True), name
    for a, b in ((one.u_ribbons, two.u_ribbons), (one.v_ribbons, two.v_ribbons)):
        assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert one.stats() == two.stats()
    coarse_one = pr.decimate(one, 1, threads=1)
    coarse_two = pr.decimate(two, 1, threads=2)
    assert np.array_equal(coarse_one.points, coarse_two.points)


def test_the_gil_is_released_while_the_library_works(bunny_points):
    counted, stop = [0], threading.Event()

    def count():
        while not stop.is_set():
            counted[0] += 1

    counter = threading.Thread(target=count)
    counter.start()
    try:
        before = counted[0]
        for _ in range(5):
            pr.estimate(bunny_points, threads=1)
        during = counted[0] - before
    finally:
        stop.set()
        counter.join()
    # Held for the whole estimation, the other thread would hardly run at all.
    assert during > 10000


def test_save_writes_the_tools_file_and_load_reads_it(bunny, tool_default, tmp_path):
    ours = tmp_path / "ours.ply"
    pr.save(bunny, ours)
    assert ours.read_bytes() == tool_default["ply"].read_bytes()
    back = pr.load(ours)
    assert back.stats() == bunny.stats()
    assert np.array_equal(back.normals, bunny.normals, equal_nan=True)
    assert [list(r) for r in back.u_ribbons] == [list(r) for r in bunny.u_ribbons]
    only_v = pr.load(tool_default["ply"], ribbons="v")
    assert only_v.u_ribbons is None and len(only_v.v_ribbons) == len(bunny.v_ribbons)
    vtp = tmp_path / "ours.vtp"
    pr.save(bunny, vtp)
    assert vtp.read_bytes().startswith(b'<VTKFile type="PolyData"')


def test_decimate_is_the_tools_lod(bunny, tmp_path):
    coarse = pr.decimate(bunny, levels=1)
    theirs = tool.tool_stats(tmp_path, "--lod", 1)
    assert_stats_equal(coarse.stats(), theirs)
    assert coarse.report["lod"] == 1 and coarse.report["lod_points"] == theirs["lod_points"]
    assert len(coarse) == theirs["lod_points"]
    # Each set is a cloud of its own: the u-set's coarse points, then the v-set's.
    u_rows, v_rows = np.concatenate(coarse.u_ribbons), np.concatenate(coarse.v_ribbons)
    assert len(u_rows) < len(bunny) and len(v_rows) < len(bunny)
    assert np.array_equal(np.sort(np.concatenate([u_rows, v_rows])), np.arange(len(coarse)))
    assert coarse.valid.all()
    twice = pr.decimate(coarse, levels=1)
    assert twice.report["lod"] == 2 and len(twice) < len(coarse)
    assert pr.decimate(bunny, 2).stats() == twice.stats()
