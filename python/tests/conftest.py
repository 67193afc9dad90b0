"""Fixtures: the bunny's points, its ribbons with the defaults, and the tool's run on it."""
import json

import pytest

import pcl_ribbons as pr
import tool


@pytest.fixture(scope="session")
def bunny_points():
    return tool.ascii_ply_points(tool.BUNNY)


@pytest.fixture(scope="session")
def bunny(bunny_points):
    return pr.estimate(bunny_points)


@pytest.fixture(scope="session")
def tool_default(tmp_path_factory):
    """pcd_to_ribbons on the bunny with its defaults: the stats, the PNG and the ribbons PLY."""
    out = tmp_path_factory.mktemp("tool_default")
    tool.run_tool(tool.BUNNY, "--stats", out / "stats.json", "--png", out / "picture.png",
                  "-o", out / "ribbons.ply")
    return {"stats": json.loads((out / "stats.json").read_text()),
            "png": out / "picture.png", "ply": out / "ribbons.ply"}
