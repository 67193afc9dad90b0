<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pcl_ribbons</name>
  <version>0.3.0</version>
  <description>
    Ribbons for the Point Cloud Library: turns an unorganized point cloud into long strips of
    points that follow consistently aligned local frames (Runions, Samavati, Prusinkiewicz,
    "Ribbons: a representation for point clouds"), and renders them as hatching, cross-hatching
    and silhouette strokes.
  </description>
  <maintainer email="pcl-ribbons@example.org">pcl_ribbons developers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>cmake</buildtool_depend>

  <!-- PCL (and through it VTK for the render component), Eigen, FLANN (PCL's kd-tree) -->
  <depend>libpcl-all-dev</depend>
  <depend>eigen</depend>
  <depend>libflann-dev</depend>
  <depend>liblz4-dev</depend>
  <depend>libx11-dev</depend>
  <build_depend>nanoflann</build_depend>
  <build_depend>cli11</build_depend>
  <build_depend>nlohmann-json-dev</build_depend>
  <!-- pcd_to_ribbons_mpi, built where OpenMPI is found (rosdep's key installs nothing on Debian,
       where libopenmpi-dev comes with PCL's VTK) -->
  <build_depend>openmpi</build_depend>
  <!-- The Python module (python/), built where pybind11 is found; it imports numpy -->
  <build_depend>pybind11-dev</build_depend>
  <build_depend>python3-dev</build_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>gtest</test_depend>
  <test_depend>tinyxml2</test_depend>
  <test_depend>python3</test_depend>
  <test_depend>python3-catkin-pkg</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>xvfb</test_depend>

  <export>
    <build_type>cmake</build_type>
  </export>
</package>
