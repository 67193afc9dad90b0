// The tool's picture is the viewer's picture: each style drawn by pcd_to_ribbons --png and by
// ribbons_viewer --screenshot for the same cloud, camera and size gives the same ink; and the
// tool's silhouette recalls the mesh's true outline (issue 17).
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>

#include <gtest/gtest.h>

#include "mesh_truth.h"
#include "test_clouds.h"

namespace {

std::string
tmp(const std::string& name)
{
  return ::testing::TempDir() + "onepath_" + std::to_string(::getpid()) + "_" + name;
}

int
run(const std::string& cmd)
{
  const int status = std::system((cmd + " >/dev/null 2>&1").c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

} // namespace

TEST(OneRenderingPath, TheToolAndTheViewerDrawTheSameInk)
{
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  for (const char* style : { "silhouette", "hatching", "cross", "shaded" }) {
    for (const char* view : { "", " --azimuth 60 --elevation 20" }) {
      const std::string png = tmp(std::string("tool_") + style + ".png");
      const std::string shot = tmp(std::string("viewer_") + style + ".png");
      const std::string common = input + " --style " + style + view + " --size 800x800";
      ASSERT_EQ(run(std::string(PCD_TO_RIBBONS) + " " + common + " -q --png " + png), 0);
      ASSERT_EQ(
        run(std::string(RIBBONS_VIEWER) + " " + common + " --screenshot " + shot + " --exit"), 0);
      const auto a = mesh_truth::inkOfPNG(png), b = mesh_truth::inkOfPNG(shot);
      const double overlap = mesh_truth::iou(a, b, 1);
      std::printf("%-10s%s: tool ink %zu, viewer ink %zu, IoU %.3f\n",
                  style,
                  view,
                  a.count(),
                  b.count(),
                  overlap);
      EXPECT_GE(overlap, 0.95) << style << view;
      std::remove(png.c_str());
      std::remove(shot.c_str());
    }
  }
}

TEST(OneRenderingPath, TheToolsSilhouetteRecallsTheTrueOutline)
{
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const auto mesh = mesh_truth::loadMesh(input);
  for (const auto& [az, el] : { std::pair<float, float>{ 0.f, 0.f }, { 60.f, 20.f } }) {
    const std::string png = tmp("silhouette.png");
    ASSERT_EQ(run(std::string(PCD_TO_RIBBONS) + " " + input +
                  " --style silhouette --size 800x800 -q --azimuth " + std::to_string(az) +
                  " --elevation " + std::to_string(el) + " --png " + png),
              0);
    const auto truth =
      mesh_truth::silhouetteTruth(mesh, mesh_truth::fittedCamera(mesh, az, el), 800, 800);
    const auto ink = mesh_truth::inkOfPNG(png);
    if (const char* keep = std::getenv("PCL_RIBBONS_KEEP_PICTURES")) {
      mesh_truth::savePGM(
        truth, std::string(keep) + "/truth_silhouette_" + std::to_string(int(az)) + ".pgm");
      mesh_truth::savePGM(
        ink, std::string(keep) + "/ink_silhouette_" + std::to_string(int(az)) + ".pgm");
    }
    const auto s = mesh_truth::scoreLines(ink, truth, 3);
    std::printf("bun_zipper silhouette, azimuth %g elevation %g: precision %.3f recall %.3f F1 "
                "%.3f (%zu true line pixels, %zu ink)\n",
                az,
                el,
                s.precision,
                s.recall,
                s.f1,
                truth.count(),
                ink.count());
    EXPECT_GT(truth.count(), 1000u);
    EXPECT_GE(s.recall, 0.90);
    std::remove(png.c_str());
  }
}
