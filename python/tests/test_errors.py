"""Bad input raises ValueError (or OSError for files) with the tool's sentence; nothing crashes."""
import subprocess

import numpy as np
import pytest

import pcl_ribbons as pr
import tool


@pytest.mark.parametrize("points", [
    np.zeros((10, 2), np.float32), np.zeros(30, np.float32), np.zeros((10, 3, 1), np.float32),
    np.zeros((3, 10), np.float64), [[1.0, 2.0]],
])
def test_wrong_shape(points):
    with pytest.raises(ValueError, match=r"points must be an \(N, 3\) array"):
        pr.estimate(points)


@pytest.mark.parametrize("dtype", [np.int64, np.int32, np.uint8, np.float16, np.complex64,
                                   np.dtype(">f4"), object, bool])
def test_wrong_dtype(dtype):
    with pytest.raises(ValueError, match="float32 or float64"):
        pr.estimate(np.ones((50, 3)).astype(dtype))


def test_integer_lists_are_a_wrong_dtype():
    with pytest.raises(ValueError, match="float32 or float64 .*; got int64"):
        pr.estimate([[0, 0, 0], [1, 0, 0], [0, 1, 0]])


def test_empty():
    with pytest.raises(ValueError, match="^the points array holds no points.$"):
        pr.estimate(np.zeros((0, 3), np.float32))


def test_all_nan():
    with pytest.raises(ValueError,
                       match="^the points array holds 20 points but none with finite coordinates.$"):
        pr.estimate(np.full((20, 3), np.nan))


def test_no_frame_sentences():
    with pytest.raises(ValueError, match="all the cloud's points are identical"):
        pr.estimate(np.ones((100, 3), np.float32))
    with pytest.raises(ValueError, match="beyond 1e18"):
        pr.estimate(np.array([[0, 0, 0], [1e20, 0, 0], [0, 1, 0]], np.float64))


def tool_sentence(*args):
    """The one line pcd_to_ribbons prints for a bad option, without its name and "(see --help)"."""
    done = subprocess.run([tool.TOOL, str(tool.BUNNY), *map(str, args)], capture_output=True,
                          text=True)
    assert done.returncode != 0
    line = done.stderr.strip()
    assert line.startswith("pcd_to_ribbons: ")
    return line[len("pcd_to_ribbons: "):].removesuffix(" (see --help)")


@pytest.mark.parametrize("keywords, options", [
    (dict(k=2), ["-k", 2]),
    (dict(wide_k=-1), ["--wide-k", -1]),
    (dict(radius=float("inf")), ["--radius", "inf"]),
    (dict(field="bogus"), ["--field", "bogus"]),
    (dict(remove_outliers=200.0), ["--remove-outliers", "200.0"]),
    (dict(threads=5000), ["--threads", 5000]),
    (dict(viewpoint="1,2"), ["--viewpoint", "1,2"]),
    (dict(ribbons="w"), ["--ribbons", "w"]),
])
def test_bad_options_get_the_tools_sentence(bunny_points, keywords, options):
    with pytest.raises(ValueError) as raised:
        pr.estimate(bunny_points[:100], **keywords)
    assert str(raised.value) == tool_sentence(*options)


def test_bad_normals(bunny_points):
    with pytest.raises(ValueError, match=r"normals must be an \(N, 3\) array .*N = 100"):
        pr.estimate(bunny_points[:100], np.zeros((99, 3)))
    with pytest.raises(ValueError, match="float32 or float64"):
        pr.estimate(bunny_points[:100], np.zeros((100, 3), np.int32))


@pytest.mark.parametrize("keywords, options", [
    (dict(style="watercolour"), ["--style", "watercolour"]),
    (dict(size=(8, 8)), ["--size", "8x8"]),
    (dict(wmax=0.0), ["--wmax", "0.0"]),
    (dict(tau=1.0), ["--tau", "1.0"]),
    (dict(elevation=100.0), ["--elevation", "100.0"]),
    (dict(camera="sensor", azimuth=10.0), ["--camera", "sensor", "--azimuth", "10.0"]),
    (dict(up=(0, 0, 1)), ["--up", "0,0,1", "--png", "{png}"]),
    (dict(up=(0, 0.0, 0)), ["--up", "0,0.0,0"]),
])
def test_bad_picture_options_get_the_tools_sentence(bunny, tmp_path, keywords, options):
    with pytest.raises(ValueError) as raised:
        pr.draw(bunny, **keywords)
    # A camera the tool checks only as it draws: it is asked for a picture it never writes.
    png = tmp_path / "never.png"
    assert str(raised.value) == tool_sentence(*(str(o).format(png=png) for o in options))
    assert not png.exists()


def test_files(bunny, tmp_path):
    with pytest.raises(FileNotFoundError, match="there is no such file"):
        pr.load(tmp_path / "missing.ply")
    with pytest.raises(ValueError):
        pr.load(tool.BUNNY)  # a cloud, not a ribbons file
    with pytest.raises(OSError, match="must end in .ply or .vtp"):
        pr.save(bunny, tmp_path / "ribbons.txt")
    with pytest.raises(OSError, match="does not exist"):
        pr.save(bunny, tmp_path / "no" / "ribbons.ply")
    with pytest.raises(ValueError, match="levels must be 1 to 8"):
        pr.decimate(bunny, 0)
