// Scores a picture the tool drew of a cloud made from bun_zipper's mesh, against the mesh seen
// with the same camera (the one the tool fits to the cloud, 0/0 degrees):
//   score_picture PICTURE.png CLOUD.pcd [--scan] [--frames FRAMES.pcd]
// prints the ink share of the object, the share of the ink in specks under 10 px, the tone (the
// correlation of the blurred ink with the true 1 - |n.v|) and the share of the object painted;
// --scan counts only the object's pixels near the cloud's points (a scan sees one side);
// --frames (the tool's --frames of the same run) fits the camera to the points with a frame, as
// the tool does (strays have none).
// Used by scripts/score-pictures.sh; the tests compute the same measures (mesh_truth.h).
#include <cstdio>
#include <cstring>
#include <string>

#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <pcl_ribbons/ribbon_frame.h>

#include "mesh_truth.h"

int
main(int argc, char** argv)
{
  bool scan = false;
  const char* frames_path = nullptr;
  for (int a = 3; a < argc; ++a) {
    if (std::strcmp(argv[a], "--scan") == 0)
      scan = true;
    else if (std::strcmp(argv[a], "--frames") == 0 && a + 1 < argc)
      frames_path = argv[++a];
    else
      argc = 0; // usage
  }
  if (argc < 3) {
    std::fprintf(stderr, "usage: score_picture PICTURE.png CLOUD.pcd [--scan] [--frames F.pcd]\n");
    return 2;
  }
  pcl::PointCloud<pcl::PointXYZ> cloud;
  if (pcl::io::loadPCDFile(argv[2], cloud) != 0) {
    std::fprintf(stderr, "score_picture: could not read %s.\n", argv[2]);
    return 1;
  }
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  if (frames_path &&
      (pcl::io::loadPCDFile(frames_path, frames) != 0 || frames.size() != cloud.size())) {
    std::fprintf(stderr,
                 "score_picture: could not read %s, or it is not the frames of %s.\n",
                 frames_path,
                 argv[2]);
    return 1;
  }
  std::vector<Eigen::Vector3f> pts;
  for (std::size_t i = 0; i < cloud.size(); ++i)
    if (!frames_path || frames[i].valid)
      pts.push_back(cloud[i].getVector3fMap());
  const auto ink = mesh_truth::inkOfPNG(argv[1]);
  const auto cam =
    pcl_ribbons::Camera::fitPoints(pts, 0.f, 0.f, static_cast<float>(ink.width) / ink.height);
  const auto mesh = mesh_truth::loadMesh(MESH_PATH);
  auto tone = mesh_truth::toneTruth(mesh, cam, ink.width, ink.height);
  if (scan) {
    const auto near = mesh_truth::nearPoints(pts, cam, ink.width, ink.height, 2);
    for (std::size_t i = 0; i < tone.v.size(); ++i)
      if (!near.on[i])
        tone.v[i] = std::nanf("");
  }
  const double share = mesh_truth::inkShare(ink, tone);
  std::printf("%s: ink share %.3f  speckle %.3f  tone %.3f\n",
              argv[1],
              share,
              mesh_truth::speckle(ink),
              mesh_truth::toneCorrelation(ink, tone));
  return 0;
}
