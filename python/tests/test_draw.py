"""draw() against pcd_to_ribbons --png, pixel for pixel (needs the X display ctest runs under)."""
import numpy as np
import pytest

import pcl_ribbons as pr
import tool


def test_draw_is_the_tools_png(bunny, tool_default):
    img = pr.draw(bunny)
    assert img.shape == (800, 800, 3) and img.dtype == np.uint8 and img.flags.c_contiguous
    theirs = tool.read_png(tool_default["png"])
    assert np.array_equal(img, theirs), f"{np.count_nonzero((img != theirs).any(axis=2))} pixels differ"
    # Ink on paper: a picture, not a blank page.
    assert 0 < np.count_nonzero(img.sum(axis=2) < 384) < img.shape[0] * img.shape[1] // 2


@pytest.mark.parametrize("options, keywords", [
    (["--style", "cross", "--size", "640x480", "--azimuth", 60, "--elevation", 20],
     dict(style="cross", size=(640, 480), azimuth=60, elevation=20)),
    (["--style", "shaded", "--size", "300x400", "--wmax", 1.2, "--up", "1,1,0"],
     dict(style="shaded", size=(300, 400), wmax=1.2, up=(1, 1, 0))),
    (["--style", "silhouette", "--size", "256x256", "--fit", "all", "--tau", 0.6],
     dict(style="silhouette", size="256x256", fit="all", tau=0.6)),
    (["--style", "hatching", "--size", "400x300", "--spacing", 0, "--distance", 0.5],
     dict(style="hatching", size=(400, 300), spacing=0, distance=0.5)),
    (["--style", "silhouette", "--size", "256x256", "--contours"],
     dict(style="silhouette", size=(256, 256), silhouettes="contours")),
    (["--style", "silhouette", "--size", "256x256", "--fins"],
     dict(style="silhouette", size=(256, 256), silhouettes="fins")),
])
def test_styles_and_cameras_are_the_tools(bunny, tmp_path, options, keywords):
    png = tmp_path / "picture.png"
    tool.run_tool(tool.BUNNY, "--png", png, *options)
    img = pr.draw(bunny, **keywords)
    theirs = tool.read_png(png)
    assert img.shape == theirs.shape
    assert np.array_equal(img, theirs), f"{np.count_nonzero((img != theirs).any(axis=2))} pixels differ"


def test_draw_after_decimate_is_the_tools_lod(bunny, tmp_path):
    png = tmp_path / "lod.png"
    tool.run_tool(tool.BUNNY, "--png", png, "--lod", 1, "--size", "400x400")
    img = pr.draw(pr.decimate(bunny, 1), size=(400, 400))
    assert np.array_equal(img, tool.read_png(png))


def test_draw_does_not_depend_on_threads(bunny):
    assert np.array_equal(pr.draw(bunny, size=(320, 320), threads=1),
                          pr.draw(bunny, size=(320, 320), threads=2))


def test_silhouettes_contours_and_fins_differ_and_a_bad_name_is_refused(bunny):
    contours = pr.draw(bunny, style="silhouette", size=(256, 256), silhouettes="contours")
    fins = pr.draw(bunny, style="silhouette", size=(256, 256), silhouettes="fins")
    # A fitted camera takes fins by default, as the tool does.
    assert np.array_equal(pr.draw(bunny, style="silhouette", size=(256, 256)), fins)
    assert not np.array_equal(contours, fins)
    with pytest.raises(ValueError, match='silhouettes must be "auto", "contours" or "fins"'):
        pr.draw(bunny, silhouettes="outline")
