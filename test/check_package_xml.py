#!/usr/bin/env python3
"""package.xml against rosdep and the CMake files: every key is one rosdep knows (the list below,
taken from rosdep's base.yaml and python.yaml), and every find_package() of the project's CMake
files is declared, test-only ones as test_depend."""
import pathlib
import re
import sys

from catkin_pkg.package import parse_package

# Keys of ros/rosdistro rosdep/base.yaml and python.yaml that this package may use.
KNOWN_ROSDEP_KEYS = {
    "cmake", "libpcl-all-dev", "eigen", "libflann-dev", "liblz4-dev", "libx11-dev", "cli11",
    "nlohmann-json-dev", "gtest", "tinyxml2", "python3", "python3-catkin-pkg", "xvfb",
    "nanoflann",  # debian: libnanoflann-dev
    "openmpi",  # debian: nothing (libopenmpi-dev comes with PCL's VTK; the set-up script names it)
    "pybind11-dev", "python3-dev", "python3-numpy", "python3-pytest",
}

# What each find_package() of the CMake files needs declared, and whether only the tests use it.
FIND_PACKAGE_KEYS = {
    "PCL": ("libpcl-all-dev", False),
    "VTK": ("libpcl-all-dev", False),  # PCL's visualization brings VTK (libvtk9-dev)
    "Eigen3": ("eigen", False),
    "X11": ("libx11-dev", False),
    "CLI11": ("cli11", False),
    "nlohmann_json": ("nlohmann-json-dev", False),
    "nanoflann": ("nanoflann", False),  # header only, the library's sources alone
    "OpenMP": (None, False),  # the compiler's own
    "MPI": ("openmpi", False),  # pcd_to_ribbons_mpi, built where found
    "Python3": ("python3-dev", False),  # the Python module, built where pybind11 is found
    "pybind11": ("pybind11-dev", False),
    "GTest": ("gtest", True),
    "tinyxml2": ("tinyxml2", True),
    "pcl_ribbons": (None, True),  # the consumer test finds this package itself
}


def main(root):
    root = pathlib.Path(root)
    pkg = parse_package(str(root / "package.xml"))
    build = {d.name for d in pkg.buildtool_depends + pkg.build_depends + pkg.build_export_depends
             + pkg.exec_depends}
    tests = {d.name for d in pkg.test_depends}
    failures = []
    for key in sorted(build | tests):
        if key not in KNOWN_ROSDEP_KEYS:
            failures.append(f"package.xml names {key}, which is not a rosdep key this test knows")
    found = set()
    for cmake in list(root.glob("CMakeLists.txt")) + list(root.glob("*/CMakeLists.txt")) + list(
            root.glob("test/consumer/CMakeLists.txt")):
        found |= set(re.findall(r"find_package\(\s*([A-Za-z0-9_]+)", cmake.read_text()))
    for name in sorted(found):
        if name not in FIND_PACKAGE_KEYS:
            failures.append(f"find_package({name}) has no rosdep key in this test's table")
            continue
        key, test_only = FIND_PACKAGE_KEYS[name]
        if key is None:
            continue
        if test_only and key not in tests and key not in build:
            failures.append(f"find_package({name}) needs <test_depend>{key}</test_depend>")
        if not test_only and key not in build:
            failures.append(f"find_package({name}) needs <depend>{key}</depend>")
    for f in failures:
        print(f)
    print(f"package.xml: {len(build | tests)} keys, {len(found)} find_package names, "
          f"{len(failures)} problems")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
