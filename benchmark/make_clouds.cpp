// Writes the clouds the quality tests and the pictures are judged on, as binary PCD, for scripts
// (scripts/make-readme-pictures.sh, scripts/score-pictures.sh) and by hand:
//   make_clouds random N out.pcd        N points at random on bun_zipper's faces (area-weighted)
//   make_clouds poisson out.pcd         a Poisson-disk resampling of the same faces (17k)
//   make_clouds scan out.pcd            a single-view scan of bun_zipper (light range noise)
//   make_clouds noisy_scan out.pcd      the same scan with range noise about the point spacing
//   make_clouds line_scan out.pcd       a scan of lines six times farther apart than their points
//   make_clouds quantised_scan out.pcd  the scan with its depths rounded to steps of three point
//                                       spacings (a Kinect-class sensor at range)
//   make_clouds dust N out.pcd          N points at random on the faces and 1% as many strays at
//                                       random in their box (dust, flying pixels)
#include <cstdio>
#include <cstdlib>
#include <string>

#include <pcl/io/pcd_io.h>

#include "quality_clouds.h"

int
main(int argc, char** argv)
{
  const std::string mesh = PCL_RIBBONS_BENCHMARK_MESH;
  const std::string kind = argc > 1 ? argv[1] : "";
  quality_clouds::Cloud::Ptr cloud;
  std::string out;
  if ((kind == "random" || kind == "dust") && argc == 4) {
    const long n = std::strtol(argv[2], nullptr, 10);
    if (n <= 0) {
      std::fprintf(
        stderr, "make_clouds: N must be a positive number of points, got %s.\n", argv[2]);
      return 2;
    }
    cloud = quality_clouds::randomResampling(mesh, static_cast<std::size_t>(n));
    if (kind == "dust")
      cloud = quality_clouds::withStrays(*cloud, 0.01);
    out = argv[3];
  }
  else if ((kind == "poisson" || kind == "scan" || kind == "noisy_scan" || kind == "line_scan" ||
            kind == "quantised_scan") &&
           argc == 3) {
    cloud = kind == "poisson"          ? quality_clouds::poissonDiskResampling(mesh, 17000)
            : kind == "scan"           ? quality_clouds::singleViewScan(mesh)
            : kind == "line_scan"      ? quality_clouds::lineScan(mesh)
            : kind == "quantised_scan" ? quality_clouds::quantisedSingleViewScan(mesh)
                                       : quality_clouds::noisySingleViewScan(mesh);
    out = argv[2];
  }
  else {
    std::fprintf(
      stderr,
      "usage: make_clouds random N out.pcd | dust N out.pcd | poisson out.pcd | "
      "scan out.pcd | noisy_scan out.pcd | line_scan out.pcd | quantised_scan out.pcd\n");
    return 2;
  }
  if (pcl::io::savePCDFileBinary(out, *cloud) != 0) {
    std::fprintf(stderr, "make_clouds: could not write %s.\n", out.c_str());
    return 1;
  }
  std::printf("%s: %zu points\n", out.c_str(), cloud->size());
  return 0;
}
