// The normals' accuracy on the judged clouds, ours against PCL's NormalEstimationOMP: mean
// unoriented angle in degrees to bun_zipper's area-weighted vertex normals (the nearest vertex's
// for the resampled clouds). The table of docs/design.md, "H_p and the weight"; built by the normal
// build, run by hand:
//   normals_benchmark [THREADS [WIDE_K]]   (WIDE_K: ours with EstimationParams::wide_k, default 32)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include <pcl_ribbons/ribbon_estimation.h>

#include "normal_errors.h"
#include "quality_clouds.h"
#include "test_clouds.h"

namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

/** Unit normals (NaN where none) of one method on a cloud. */
using NormalsOf = std::function<std::vector<Eigen::Vector3f>(const Cloud::ConstPtr&)>;

std::vector<Eigen::Vector3f>
ours(const Cloud::ConstPtr& cloud, int threads, int wide_k)
{
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  if (wide_k >= 0) {
    pcl_ribbons::EstimationParams p = est.getParams();
    p.wide_k = wide_k;
    est.setParams(p);
  }
  est.setNumberOfThreads(threads);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  est.compute(frames);
  return normal_errors::normalsOf(frames);
}

} // namespace

int
main(int argc, char** argv)
{
  const int threads = argc > 1 ? std::atoi(argv[1]) : 2;
  if (threads <= 0) {
    std::fprintf(
      stderr, "normals_benchmark: THREADS must be a positive number, got %s.\n", argv[1]);
    return 2;
  }
  const int wide_k = argc > 2 ? std::atoi(argv[2]) : -1;
  if (argc > 2 && wide_k < 0) {
    std::fprintf(stderr, "normals_benchmark: WIDE_K must be 0 or more, got %s.\n", argv[2]);
    return 2;
  }
  const std::string mesh = PCL_RIBBONS_BENCHMARK_MESH;
  const auto bunny = test_clouds::bunnyMesh();

  struct Row
  {
    const char* name;
    Cloud::Ptr cloud;
  };
  const Row rows[] = {
    { "bun_zipper_vertices", bunny.cloud },
    { "random_100k", quality_clouds::randomResampling(mesh, 100000) },
    { "single_view_scan", quality_clouds::singleViewScan(mesh) },
    { "noisy_scan", quality_clouds::noisySingleViewScan(mesh) },
    { "quantised_scan", quality_clouds::quantisedSingleViewScan(mesh) },
    { "line_scan", quality_clouds::lineScan(mesh) },
  };
  const std::pair<const char*, NormalsOf> methods[] = {
    { "ours", [&](const Cloud::ConstPtr& c) { return ours(c, threads, wide_k); } },
    { "pcl_k12",
      [&](const Cloud::ConstPtr& c) { return normal_errors::pclNormals(c, 12, threads); } },
    { "pcl_k32",
      [&](const Cloud::ConstPtr& c) { return normal_errors::pclNormals(c, 32, threads); } },
  };
  std::printf("%-22s %8s", "cloud", "points");
  for (const auto& m : methods)
    std::printf(" %9s", m.first);
  std::printf("   (mean unoriented normal error, degrees)\n");
  for (const auto& row : rows) {
    std::printf("%-22s %8zu", row.name, row.cloud->size());
    for (const auto& m : methods)
      std::printf(" %9.2f",
                  normal_errors::againstTheBunnysFaces(*row.cloud, m.second(row.cloud)).mean);
    std::printf("\n");
    std::fflush(stdout);
  }
  return 0;
}
