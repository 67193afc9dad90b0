"""What the tests share: the bundled data, pcd_to_ribbons (its path from CMake), a PNG reader."""
import json
import os
import pathlib
import struct
import subprocess
import zlib

import numpy as np

DATA = pathlib.Path(os.environ["PCL_RIBBONS_TEST_DATA"])
BUNNY = DATA / "bun_zipper.ply"
TOOL = os.environ["PCD_TO_RIBBONS"]


def ascii_ply_points(path):
    """The x, y, z of an ASCII PLY's vertices as float32 (the bundled bunny is one)."""
    with open(path, "rb") as f:
        names, vertices, in_vertex = [], 0, False
        for line in f:
            words = line.split()
            if words[:1] == [b"format"]:
                assert words[1] == b"ascii", f"{path} is not an ASCII PLY"
            elif words[:1] == [b"element"]:
                in_vertex = words[1] == b"vertex"
                if in_vertex:
                    vertices = int(words[2])
            elif words[:1] == [b"property"] and in_vertex:
                names.append(words[-1].decode())
            elif words[:1] == [b"end_header"]:
                break
        columns = [names.index(a) for a in "xyz"]
        return np.loadtxt(f, dtype=np.float32, usecols=columns, max_rows=vertices)


def run_tool(*args):
    """Runs pcd_to_ribbons quietly; fails the test with its stderr if it fails."""
    done = subprocess.run([TOOL, *map(str, args), "-q"], capture_output=True, text=True)
    assert done.returncode == 0, f"pcd_to_ribbons {args} exited {done.returncode}: {done.stderr}"
    return done


def tool_stats(tmp_path, *args, input=BUNNY):
    """The tool's --stats JSON for INPUT and the options."""
    out = tmp_path / "stats.json"
    run_tool(input, "--stats", out, *args)
    return json.loads(out.read_text())


def read_png(path):
    """An 8-bit RGB or RGBA PNG as an (H, W, 3) uint8 array, top row first (no library needed)."""
    data = pathlib.Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    at, idat, header = 8, b"", None
    while at < len(data):
        length, kind = struct.unpack(">I4s", data[at:at + 8])
        body = data[at + 8:at + 8 + length]
        at += 12 + length
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
    width, height, depth, colour, _, _, interlace = header
    assert depth == 8 and colour in (2, 6) and interlace == 0, f"unexpected PNG kind {header}"
    bpp = 3 if colour == 2 else 4
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(height, 1 + width * bpp)
    rows = np.zeros((height, width * bpp), dtype=np.uint8)
    prior = np.zeros(width * bpp, dtype=np.int32)
    for y in range(height):
        kind, line = raw[y, 0], raw[y, 1:].astype(np.int32)
        if kind == 0:
            out = line
        elif kind == 1:  # Sub: each byte plus the one bpp to its left
            out = line.copy()
            for x in range(bpp, len(out)):
                out[x] = (out[x] + out[x - bpp]) & 255
        elif kind == 2:  # Up
            out = (line + prior) & 255
        elif kind == 3:  # Average
            out = line.copy()
            for x in range(len(out)):
                left = out[x - bpp] if x >= bpp else 0
                out[x] = (out[x] + (left + prior[x]) // 2) & 255
        elif kind == 4:  # Paeth
            out = line.copy()
            for x in range(len(out)):
                a = out[x - bpp] if x >= bpp else 0
                b = prior[x]
                c = prior[x - bpp] if x >= bpp else 0
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                out[x] = (out[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        else:
            raise AssertionError(f"unknown PNG filter {kind}")
        rows[y] = out
        prior = out
    return rows.reshape(height, width, bpp)[:, :, :3]
