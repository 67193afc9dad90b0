// pcd_to_ribbons end to end: outputs load back and agree with the library; bad input fails cleanly.
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <pcl/common/common.h>
#include <pcl/common/io.h>
#include <pcl/features/normal_3d_omp.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <tinyxml2.h>

#include <pcl_ribbons/ribbon_decimator.h>
#include <pcl_ribbons/ribbon_estimation.h>
#include <pcl_ribbons/ribbon_io.h>
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/ribbon_statistics.h>

#include "quality_clouds.h"
#include "ribbon_checks.h"
#include "test_clouds.h"

namespace {

struct ToolRun
{
  int code;
  std::string err;
};

/** Runs the tool with arguments (a shell string), stderr captured. */
ToolRun
tool(const std::string& args, const std::string& env = "")
{
  // One file a test process: ctest runs the tests of this file side by side.
  const std::string err_file =
    ::testing::TempDir() + "pcd_to_ribbons_stderr_" + std::to_string(::getpid()) + ".txt";
  const std::string cmd = env + " " + PCD_TO_RIBBONS + " " + args + " >/dev/null 2>" + err_file;
  const int status = std::system(cmd.c_str());
  std::ifstream in(err_file);
  std::string err((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return { WIFEXITED(status) ? WEXITSTATUS(status) : -1, err };
}

/** A file's whole text ("" if it cannot be read). */
std::string
fileText(const std::string& path)
{
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

/**
 * Runs the tool with arguments and --stats (expecting success): what it printed on stdout (its
 * report), the stats into `stats`.
 */
std::string
toolReport(const std::string& args, nlohmann::json& stats)
{
  const std::string base =
    ::testing::TempDir() + "pcd_to_ribbons_report_" + std::to_string(::getpid());
  const std::string json = base + ".json", out = base + ".txt";
  const std::string cmd =
    std::string(PCD_TO_RIBBONS) + " " + args + " --stats " + json + " >" + out + " 2>/dev/null";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream(json) >> stats;
  return fileText(out);
}

bool
exists(const std::string& path)
{
  struct stat st;
  return ::stat(path.c_str(), &st) == 0;
}

std::string
tmp(const std::string& name)
{
  const std::string p = ::testing::TempDir() + name;
  std::remove(p.c_str());
  return p;
}

/** Every second of the run accounted for in a stats file: total is the sum of the others. */
void
expectEverySecondCounted(const nlohmann::json& j)
{
  double sum = 0.0;
  for (const char* k : { "load",
                         "estimation",
                         "linking",
                         "decimation",
                         "rendering",
                         "writing",
                         "statistics",
                         "other" }) {
    ASSERT_TRUE(j["timings_s"].contains(k)) << k;
    EXPECT_GE(j["timings_s"][k].get<double>(), 0.0) << k;
    sum += j["timings_s"][k].get<double>();
  }
  EXPECT_NEAR(j["timings_s"]["total"].get<double>(), sum, 1e-9);
}

} // namespace

TEST(PcdToRibbons, EveryOutputLoadsBackAndAgreesWithTheLibrary)
{
  const std::string ply = tmp("e2e.ply"), frames = tmp("e2e.pcd"), png = tmp("e2e.png"),
                    svg = tmp("e2e.svg"), stats = tmp("e2e.json");
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const ToolRun r = tool(input + " --seed 9 --threads 2 -o " + ply + " --frames " + frames +
                         " --png " + png + " --svg " + svg + " --stats " + stats);
  ASSERT_EQ(r.code, 0) << r.err;

  // The library, same input and seed.
  const auto bunny = test_clouds::bunnyMesh();
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(bunny.cloud);
  est.setSeed(9);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> lib_frames;
  est.compute(lib_frames);
  const auto& graph = *est.getGraph();
  pcl_ribbons::RibbonLinker linker;
  linker.setInputGraph(est.getGraph());
  linker.setSeed(9);
  pcl_ribbons::RibbonSet u, v;
  linker.compute(u, v);
  const auto su = pcl_ribbons::computeRibbonStatistics(u, graph);
  const auto sv = pcl_ribbons::computeRibbonStatistics(v, graph);

  const auto file = pcl_ribbons::loadRibbonsPLY(ply);
  ASSERT_EQ(file.sets.size(), 2u);
  EXPECT_EQ(file.sets[0].points, u.points);
  EXPECT_EQ(file.sets[1].points, v.points);
  EXPECT_EQ(file.graph.rows(), bunny.cloud->size());

  pcl::PCLPointCloud2 merged;
  ASSERT_EQ(pcl::io::loadPCDFile(frames, merged), 0);
  std::string names;
  for (const auto& f : merged.fields)
    names += f.name + " ";
  for (const char* want : { "x ",
                            "confidence ",
                            "intensity ",
                            "normal_x ",
                            "u_x ",
                            "v_z ",
                            "scale ",
                            "left ",
                            "down ",
                            "valid " })
    EXPECT_NE(names.find(want), std::string::npos) << want << "missing from " << names;
  EXPECT_EQ(names.find("_ "), std::string::npos) << "padding written: " << names;
  {
    // A binary PCD, written in blocks by the tool (not PCL's mapped writer).
    std::ifstream head(frames, std::ios::binary);
    std::string line, data;
    while (std::getline(head, line) && line.rfind("DATA", 0) != 0) {
    }
    EXPECT_EQ(line, "DATA binary");
  }
  pcl::PointCloud<pcl_ribbons::RibbonFrame> back;
  pcl::fromPCLPointCloud2(merged, back);
  ASSERT_EQ(back.size(), lib_frames.size());
  // Every field of every row, to the bit (NaN where there is no frame), from the frames PCD and
  // from the ribbons PLY.
  const pcl::PointCloud<pcl_ribbons::RibbonFrame> graph_back =
    pcl_ribbons::toFrameCloud(file.graph);
  for (std::size_t i = 0; i < back.size(); ++i) {
    ASSERT_NO_FATAL_FAILURE(ribbon_checks::expectSameFrame(back[i], lib_frames[i])) << i;
    ASSERT_NO_FATAL_FAILURE(ribbon_checks::expectSameFrame(graph_back[i], lib_frames[i])) << i;
    // The PLY has no k1, k2; the PCD has.
    ASSERT_EQ(std::memcmp(&back[i].k1, &lib_frames[i].k1, sizeof(float)), 0) << i;
  }

  std::ifstream pngf(png, std::ios::binary);
  char magic[4] = { 0 };
  pngf.read(magic, 4);
  EXPECT_EQ(std::string(magic + 1, 3), "PNG");
  tinyxml2::XMLDocument doc;
  EXPECT_EQ(doc.LoadFile(svg.c_str()), tinyxml2::XML_SUCCESS);

  std::ifstream sj(stats);
  const auto j = nlohmann::json::parse(sj);
  EXPECT_EQ(j["points"], bunny.cloud->size());
  EXPECT_EQ(j["valid_points"], bunny.cloud->size());
  EXPECT_EQ(j["threads"], 2);
  EXPECT_EQ(j["u"]["ribbons"], su.ribbons);
  EXPECT_DOUBLE_EQ(j["u"]["weighted_mean_length"].get<double>(), su.weighted_mean_length);
  EXPECT_DOUBLE_EQ(j["u"]["turning_angle_deg_mean"].get<double>(), su.turning_angle_deg_mean);
  EXPECT_DOUBLE_EQ(j["v"]["mean_length"].get<double>(), sv.mean_length);
  EXPECT_DOUBLE_EQ(j["v"]["step_over_h_p95"].get<double>(), sv.step_over_h_p95);
  EXPECT_DOUBLE_EQ(j["uv_abs_cos_mean"].get<double>(), pcl_ribbons::meanUVAbsCos(u, v, graph));
  expectEverySecondCounted(j);
  EXPECT_GT(j["timings_s"]["writing"].get<double>(), 0.0);
  EXPECT_FALSE(j["version"].get<std::string>().empty());
  EXPECT_EQ(j["input"]["path"], input);
  EXPECT_EQ(j["input"]["points"], bunny.cloud->size());
  for (const char* k : { "k",
                         "wide_k",
                         "radius",
                         "seed",
                         "threads",
                         "style",
                         "wmax",
                         "tau",
                         "spacing",
                         "lod",
                         "ribbons",
                         "viewpoint",
                         "links",
                         "field" })
    EXPECT_TRUE(j["parameters"].contains(k)) << k;
  EXPECT_EQ(j["parameters"]["seed"], 9);
  EXPECT_EQ(j["parameters"]["field"], "paper");
}

TEST(PcdToRibbons, TheRecordedParametersRepeatTheRun)
{
  const std::string first = tmp("repeat1.json"), second = tmp("repeat2.json");
  const std::string input = test_clouds::dataPath("milk.pcd");
  ASSERT_EQ(tool(input +
                 " --seed 5 -k 14 --wide-k 20 --one-sided-links --ribbons both --lod 1 --style "
                 "cross --wmax 0.8 --tau 0.2 --spacing 5 --field curvature --remove-outliers 2 "
                 "--stats " +
                 first)
              .code,
            0);
  std::ifstream in(first);
  const auto j = nlohmann::json::parse(in);
  const auto& p = j["parameters"];
  std::string args = j["input"]["path"].get<std::string>();
  args += " -k " + std::to_string(p["k"].get<int>()) + " --wide-k " +
          std::to_string(p["wide_k"].get<int>()) + " --seed " +
          std::to_string(p["seed"].get<std::uint64_t>()) + " --threads " +
          std::to_string(p["threads"].get<unsigned>()) + " --ribbons " +
          p["ribbons"].get<std::string>() + " --lod " + std::to_string(p["lod"].get<int>()) +
          " --style " + p["style"].get<std::string>() + " --wmax " +
          std::to_string(p["wmax"].get<double>()) + " --tau " +
          std::to_string(p["tau"].get<double>()) + " --spacing " +
          std::to_string(p["spacing"].get<double>()) + " --field " + p["field"].get<std::string>();
  if (p["links"] == "one-sided")
    args += " --one-sided-links";
  args += " --remove-outliers " + std::to_string(p["remove_outliers"].get<double>());
  if (p["keep_strays"].get<bool>())
    args += " --keep-strays";
  if (p["keep_depth_steps"].get<bool>())
    args += " --keep-depth-steps";
  if (!p["viewpoint"].is_null())
    args += " --viewpoint " + p["viewpoint"].get<std::string>();
  ASSERT_EQ(tool(args + " --stats " + second).code, 0) << args;
  std::ifstream in2(second);
  const auto j2 = nlohmann::json::parse(in2);
  EXPECT_EQ(j2["u"], j["u"]);
  EXPECT_EQ(j2["v"], j["v"]);
  EXPECT_EQ(j2["parameters"], j["parameters"]);
  EXPECT_EQ(p["wide_k"], 20);
  EXPECT_EQ(p["field"], "curvature");
  EXPECT_EQ(p["remove_outliers"], 2.0);
  EXPECT_EQ(j2["outliers_removed"], j["outliers_removed"]);
  // Without --wide-k the default (32) gives other ribbons: the option reaches the estimation.
  const std::string third = tmp("repeat3.json");
  ASSERT_EQ(tool(input +
                 " --seed 5 -k 14 --one-sided-links --ribbons both --lod 1 --style cross "
                 "--wmax 0.8 --tau 0.2 --stats " +
                 third)
              .code,
            0);
  std::ifstream in3(third);
  const auto j3 = nlohmann::json::parse(in3);
  EXPECT_EQ(j3["parameters"]["wide_k"], 32);
  EXPECT_NE(j3["u"], j["u"]);
}

TEST(PcdToRibbons, OneSidedLinksAreThePapers)
{
  const std::string stats = tmp("one_sided.json");
  const ToolRun r = tool(test_clouds::dataPath("bun_zipper.ply") +
                         " --one-sided-links --ribbons u --seed 9 --stats " + stats);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto bunny = test_clouds::bunnyMesh();
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(bunny.cloud);
  est.setSeed(9);
  est.setMutualLinks(false);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  est.compute(frames);
  const auto graph = pcl_ribbons::makeRibbonGraph(*bunny.cloud, frames);
  pcl_ribbons::LinkerParams params;
  params.seed = 9;
  const auto u = pcl_ribbons::linkRibbons(graph, pcl_ribbons::RibbonDirection::u, params);
  std::ifstream sj(stats);
  const auto j = nlohmann::json::parse(sj);
  EXPECT_EQ(j["u"]["ribbons"], u.size());
  EXPECT_DOUBLE_EQ(j["u"]["weighted_mean_length"].get<double>(),
                   pcl_ribbons::computeRibbonStatistics(u, graph).weighted_mean_length);
}

TEST(PcdToRibbons, ViewpointOrientsTheFrames)
{
  // milk.pcd is a single-view scan whose VIEWPOINT is the origin: both forms agree.
  const std::string input = test_clouds::dataPath("milk.pcd");
  const std::string given = tmp("vp_given.pcd"), sensor = tmp("vp_sensor.pcd"),
                    none = tmp("vp_none.pcd");
  ASSERT_EQ(tool(input + " --viewpoint 0,0,0 --frames " + given).code, 0);
  ASSERT_EQ(tool(input + " --viewpoint sensor --frames " + sensor).code, 0);
  ASSERT_EQ(tool(input + " --frames " + none).code, 0);
  pcl::PointCloud<pcl::PointXYZ> xyz;
  pcl::PointCloud<pcl_ribbons::RibbonFrame> a, b, c;
  ASSERT_EQ(pcl::io::loadPCDFile(given, xyz), 0);
  ASSERT_EQ(pcl::io::loadPCDFile(given, a), 0);
  ASSERT_EQ(pcl::io::loadPCDFile(sensor, b), 0);
  ASSERT_EQ(pcl::io::loadPCDFile(none, c), 0);
  std::size_t valid = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (!a[i].valid)
      continue;
    ++valid;
    ASSERT_EQ(a[i].oriented, 1);
    ASSERT_EQ(c[i].oriented, 0);
    ASSERT_GE(a[i].getNormalVector3fMap().dot(-xyz[i].getVector3fMap()), 0.f) << i;
    ASSERT_EQ(a[i].getNormalVector3fMap(), b[i].getNormalVector3fMap()) << i;
  }
  EXPECT_GT(valid, a.size() / 2);
}

TEST(PcdToRibbons, VtpAndOneSet)
{
  const std::string vtp = tmp("one.vtp");
  const ToolRun r = tool(test_clouds::dataPath("milk.pcd") + " --ribbons u -o " + vtp);
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream in(vtp, std::ios::binary);
  std::string head(200, '\0');
  in.read(&head[0], 200);
  EXPECT_NE(head.find("<VTKFile type=\"PolyData\""), std::string::npos) << head;
  EXPECT_NE(head.find("vtkLZ4DataCompressor"), std::string::npos) << head;
}

TEST(PcdToRibbons, FieldCurvatureWritesPrincipalCurvaturesAndFieldInputFollowsTheFile)
{
  // --field curvature: k1 and k2 in the frames PCD (finite where there is a frame) and the VTP.
  const std::string frames = tmp("field_frames.pcd"), vtp = tmp("field.vtp");
  const ToolRun r = tool(test_clouds::dataPath("bun_zipper.ply") + " --field curvature --frames " +
                         frames + " -o " + vtp);
  ASSERT_EQ(r.code, 0) << r.err;
  pcl::PointCloud<pcl_ribbons::RibbonFrame> f;
  ASSERT_EQ(pcl::io::loadPCDFile(frames, f), 0);
  std::size_t finite = 0, valid = 0;
  for (const auto& x : f) {
    valid += x.valid;
    finite += x.valid && std::isfinite(x.k1) && std::isfinite(x.k2) &&
              std::abs(x.k1) >= std::abs(x.k2) * 0.5f;
  }
  EXPECT_GT(finite, valid * 9 / 10);
  std::ifstream in(vtp, std::ios::binary);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("Name=\"k1\""), std::string::npos);
  EXPECT_NE(text.find("Name=\"k2\""), std::string::npos);

  // --field input: the file's dir_x dir_y dir_z, here 30 degrees off the circles of a cylinder.
  const std::string cloud = tmp("helix.pcd"), helix_frames = tmp("helix_frames.pcd");
  {
    const auto c = test_clouds::cylinder(4000, 1.f, 2.f, 3);
    std::ofstream out(cloud);
    out << "VERSION 0.7\nFIELDS x y z dir_x dir_y dir_z\nSIZE 4 4 4 4 4 4\nTYPE F F F F F F\n"
           "COUNT 1 1 1 1 1 1\nWIDTH "
        << c->size() << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << c->size()
        << "\nDATA ascii\n";
    const float a = 30.f * float(M_PI) / 180.f;
    for (const auto& p : *c) {
      const Eigen::Vector3f circle = Eigen::Vector3f(-p.y, p.x, 0.f).normalized();
      const Eigen::Vector3f d = std::cos(a) * circle + std::sin(a) * Eigen::Vector3f::UnitZ();
      out << p.x << " " << p.y << " " << p.z << " " << d.x() << " " << d.y() << " " << d.z()
          << "\n";
    }
  }
  const ToolRun h = tool(cloud + " --field input --frames " + helix_frames);
  ASSERT_EQ(h.code, 0) << h.err;
  pcl::PointCloud<pcl_ribbons::RibbonFrame> hf;
  pcl::PointCloud<pcl_ribbons::Direction> dirs;
  ASSERT_EQ(pcl::io::loadPCDFile(helix_frames, hf), 0);
  ASSERT_EQ(pcl::io::loadPCDFile(cloud, dirs), 0);
  double angle = 0.0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < hf.size(); ++i)
    if (hf[i].valid) {
      const Eigen::Vector3f d(dirs[i].dir_x, dirs[i].dir_y, dirs[i].dir_z);
      angle += std::acos(std::min(1.f, std::abs(hf[i].getUVector3fMap().dot(d.normalized()))));
      ++n;
    }
  EXPECT_LT(angle / static_cast<double>(n) * 180.0 / M_PI, 5.0);

  // Without the fields: a sentence that names them, exit 2, nothing written.
  const std::string nothing = tmp("no_field.pcd");
  const ToolRun bad =
    tool(test_clouds::dataPath("milk.pcd") + " --field input --frames " + nothing);
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("dir_x"), std::string::npos) << bad.err;
  EXPECT_FALSE(exists(nothing));
}

TEST(PcdToRibbons, FramesKeepTheViewpoint)
{
  const std::string input = tmp("vp_in.pcd"), out = tmp("vp_out.pcd");
  pcl::PointCloud<pcl::PointXYZ> cloud;
  for (int j = 0; j < 20; ++j)
    for (int i = 0; i < 20; ++i)
      cloud.push_back(pcl::PointXYZ(0.1f * i, 0.17f * j, 0.01f * ((i * 7 + j * 3) % 5)));
  cloud.sensor_origin_ = Eigen::Vector4f(1.f, 2.f, 3.f, 0.f);
  cloud.sensor_orientation_ = Eigen::Quaternionf(Eigen::AngleAxisf(0.5f, Eigen::Vector3f::UnitY()));
  ASSERT_EQ(pcl::io::savePCDFileBinary(input, cloud), 0);
  ASSERT_EQ(tool(input + " --frames " + out).code, 0);
  pcl::PCLPointCloud2 back;
  Eigen::Vector4f origin;
  Eigen::Quaternionf orientation;
  ASSERT_EQ(pcl::io::loadPCDFile(out, back, origin, orientation), 0);
  EXPECT_TRUE(origin.head<3>().isApprox(Eigen::Vector3f(1.f, 2.f, 3.f)));
  EXPECT_TRUE(orientation.isApprox(cloud.sensor_orientation_));
}

TEST(PcdToRibbons, OptionsSayWhatWasExpected)
{
  const std::string bunny = test_clouds::dataPath("bunny.pcd");
  const ToolRun typo = tool(bunny + " --thraeds 2");
  EXPECT_EQ(typo.code, 2);
  EXPECT_NE(typo.err.find("did you mean --threads?"), std::string::npos) << typo.err;
  for (const char* bad : { "--azimuth nan", "--elevation inf", "--distance -1", "--wmax nan" }) {
    const ToolRun r = tool(bunny + " " + bad);
    EXPECT_NE(r.code, 0) << bad;
    EXPECT_NE(r.err.find("expected"), std::string::npos) << bad << ": " << r.err;
  }
  const ToolRun size = tool(bunny + " --size 800by600");
  EXPECT_EQ(size.code, 2);
  EXPECT_NE(size.err.find("WIDTHxHEIGHT"), std::string::npos) << size.err;
  EXPECT_EQ(tool(bunny + " --output " + tmp("long_output.ply")).code, 0);
  EXPECT_TRUE(exists(::testing::TempDir() + "long_output.ply"));
}

namespace {

/** A bad run: its code, a message naming the problem, and no output file left behind. */
void
expectRefused(const std::string& args,
              int code,
              const std::string& message,
              const std::string& env = "")
{
  const std::string out = tmp("refused.ply"), stats = tmp("refused.json");
  const ToolRun r = tool(args + " -o " + out + " --stats " + stats, env);
  EXPECT_EQ(r.code, code) << args << ": " << r.err;
  EXPECT_NE(r.err.find(message), std::string::npos) << args << ": " << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << "one sentence: " << r.err;
  EXPECT_FALSE(exists(out)) << args;
  EXPECT_FALSE(exists(stats)) << args;
}

std::string
writeFile(const std::string& name, const std::string& text)
{
  const std::string p = tmp(name);
  std::ofstream(p) << text;
  return p;
}

} // namespace

TEST(PcdToRibbons, BadInputIsRefusedWithItsOwnMessageAndCode)
{
  const std::string bunny = test_clouds::dataPath("bunny.pcd");
  expectRefused("/nonexistent/cloud.pcd", 3, "there is no such file");
  expectRefused(writeFile("garbage.pcd", "this is not a point cloud\n"), 4, "unknown line");
  expectRefused(
    writeFile("garbage.ply", "ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n"), 4, "");
  {
    std::ifstream car(test_clouds::dataPath("car6.pcd"), std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(car)), std::istreambuf_iterator<char>());
    expectRefused(writeFile("truncated.pcd", bytes.substr(0, bytes.size() / 2)), 4, "does not fit");
  }
  expectRefused(writeFile("cloud.xyz", "1 2 3\n"), 5, "clouds are read from .pcd and .ply files");
  expectRefused(writeFile("empty.pcd",
                          "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\n"
                          "HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n"),
                6,
                "holds no points");
  expectRefused(writeFile("nan.pcd",
                          "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\n"
                          "HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\nnan nan nan\n"
                          "nan nan nan\n"),
                7,
                "none with finite coordinates");
  expectRefused(bunny + " -k 2", 8, "-k: expected a number in [3, 1000]; got 2");
  expectRefused(bunny + " --viewpoint 1,2", 2, "--viewpoint must be sensor or three numbers");
  expectRefused(bunny + " --tau 1.5", 9, "--tau: expected a number in [0, 1)");
  expectRefused(bunny + " --wmax 0", 9, "--wmax: expected a number in");
  expectRefused(bunny + " --frames /nonexistent/dir/f.pcd", 10, "does not exist");
  expectRefused(bunny + " --png out.jpg", 10, "must end in .png");
  expectRefused(bunny + " --png " + tmp("nodisplay.png"), 11, "no display", "env -u DISPLAY");
  expectRefused(bunny + " --style watercolour", 2, "--style");
  expectRefused(bunny + " --no-such-option", 2, "");
}

TEST(RibbonsViewer, StartsRendersAFrameAndExits)
{
  const std::string png = tmp("viewer.png");
  const std::string cmd = std::string(RIBBONS_VIEWER) + " " + test_clouds::dataPath("bunny.pcd") +
                          " --style cross --size 320x240 --screenshot " + png +
                          " --exit >/dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  ASSERT_TRUE(exists(png));
  std::ifstream f(png, std::ios::binary);
  char magic[4] = { 0 };
  f.read(magic, 4);
  EXPECT_EQ(std::string(magic + 1, 3), "PNG");
  // A ribbons file (pcd_to_ribbons -o) shown as it is: the same picture as from the cloud.
  const std::string ply = tmp("viewer.ply"), again = tmp("viewer_again.png");
  ASSERT_EQ(tool(test_clouds::dataPath("bunny.pcd") + " -o " + ply).code, 0);
  const std::string from_file = std::string(RIBBONS_VIEWER) + " " + ply +
                                " --ribbons-input --style cross --size 320x240 --screenshot " +
                                again + " --exit >/dev/null 2>&1";
  ASSERT_EQ(std::system(from_file.c_str()), 0);
  std::ifstream a(png, std::ios::binary), b(again, std::ios::binary);
  const std::string pa((std::istreambuf_iterator<char>(a)), std::istreambuf_iterator<char>());
  const std::string pb((std::istreambuf_iterator<char>(b)), std::istreambuf_iterator<char>());
  EXPECT_EQ(pa, pb);
  // A cloud given as a ribbons file: refused with the tool's code and sentence (unknown
  // extension), not as an unreadable file.
  const std::string wrong = std::string(RIBBONS_VIEWER) + " " + test_clouds::dataPath("bunny.pcd") +
                            " --ribbons-input --exit";
  const int refused = std::system((wrong + " >/dev/null 2>&1").c_str());
  EXPECT_TRUE(WIFEXITED(refused));
  EXPECT_EQ(WEXITSTATUS(refused), 5);
  EXPECT_EQ(tool(test_clouds::dataPath("bunny.pcd") + " --ribbons-input").code, 5);
  // Without a display it says so and fails cleanly, without a crash.
  const std::string none = "env -u DISPLAY " + std::string(RIBBONS_VIEWER) + " " +
                           test_clouds::dataPath("bunny.pcd") + " --exit >/dev/null 2>&1";
  const int status = std::system(none.c_str());
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 11);
}

#include <pcl_ribbons/ribbon_decimator.h>

TEST(PcdToRibbons, LodDrawsAndWritesTheDecimatedRibbons)
{
  const std::string ply = tmp("lod.ply"), stats = tmp("lod.json"), svg = tmp("lod.svg");
  const ToolRun r = tool(test_clouds::dataPath("bun_zipper.ply") + " --ribbons v --lod 2 -o " +
                         ply + " --stats " + stats + " --svg " + svg);
  ASSERT_EQ(r.code, 0) << r.err;
  // The library: v-ribbons, two levels.
  const auto bunny = test_clouds::bunnyMesh();
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(bunny.cloud);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  est.compute(frames);
  pcl_ribbons::RibbonDecimator dec;
  dec.setInput(est.getGraph(),
               std::make_shared<const pcl_ribbons::RibbonSet>(
                 pcl_ribbons::linkRibbons(*est.getGraph(), pcl_ribbons::RibbonDirection::v)));
  dec.setLevels(2);
  const auto level = dec.computeCoarsest();

  const auto file = pcl_ribbons::loadRibbonsPLY(ply);
  ASSERT_EQ(file.sets.size(), 1u);
  EXPECT_EQ(file.graph.rows(), level.graph.size());
  EXPECT_EQ(file.sets[0].offsets, level.ribbons.offsets);
  std::ifstream sj(stats);
  const auto j = nlohmann::json::parse(sj);
  EXPECT_EQ(j["lod"], 2);
  EXPECT_EQ(j["lod_points"], level.graph.size());
  EXPECT_EQ(j["points"], bunny.cloud->size());
  EXPECT_TRUE(j["uv_abs_cos_mean"].is_null());
  EXPECT_EQ(j["v"]["ribbons"], level.ribbons.size());
  EXPECT_TRUE(exists(svg));

  expectRefused(test_clouds::dataPath("bunny.pcd") + " --lod 9", 2, "--lod: Value 9 not in range");
}

TEST(PcdToRibbons, TiledRunWritesRibbonsThatLoadBackTheSameForAnyThreadCount)
{
  // A binary PCD (read a block at a time) of bun_zipper's vertices, three times over with a
  // small offset, and the ASCII PLY itself (loaded whole).
  const auto bunny = test_clouds::bunnyMesh();
  pcl::PointCloud<pcl::PointXYZ> cloud;
  for (int copy = 0; copy < 3; ++copy)
    for (const auto& p : *bunny.cloud)
      cloud.push_back(pcl::PointXYZ(p.x + 0.2f * copy, p.y, p.z));
  cloud.push_back(pcl::PointXYZ(std::numeric_limits<float>::quiet_NaN(), 0.f, 0.f));
  const std::string input = tmp("tiled_in.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(input, cloud), 0);
  const std::string one = tmp("tiled1.ply"), two = tmp("tiled2.ply"), stats = tmp("tiled.json");
  ToolRun r = tool(input + " --tile-size 0.05 --threads 1 -o " + one);
  ASSERT_EQ(r.code, 0) << r.err;
  r = tool(input + " --tile-size 0.05 --threads 2 -o " + two + " --stats " + stats);
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream a(one, std::ios::binary), b(two, std::ios::binary);
  const std::string bytes_one((std::istreambuf_iterator<char>(a)),
                              std::istreambuf_iterator<char>());
  const std::string bytes_two((std::istreambuf_iterator<char>(b)),
                              std::istreambuf_iterator<char>());
  EXPECT_FALSE(bytes_one.empty());
  EXPECT_EQ(bytes_one, bytes_two);

  const pcl_ribbons::RibbonFileContents c = pcl_ribbons::loadRibbonsPLY(one);
  ASSERT_EQ(c.graph.rows(), cloud.size());
  ASSERT_EQ(c.sets.size(), 2u);
  EXPECT_LT(c.graph.node[cloud.size() - 1], 0); // the NaN row has no node
  for (const auto& set : c.sets)
    for (std::size_t p = 0; p < c.graph.size(); ++p)
      EXPECT_EQ(set.ribbon_of[p] >= 0, c.graph.valid[p] != 0) << p;
  std::ifstream js(stats);
  const auto j = nlohmann::json::parse(js);
  EXPECT_GE(j["tiles"]["tiles"].get<int>(), 8);
  EXPECT_GT(j["tiles"]["cross_tile_links"].get<int>(), 0);
  EXPECT_EQ(j["tiles"]["inexact_points"].get<int>(), 0);
  EXPECT_GT(j["u"]["weighted_mean_length"].get<double>(), 20.0);
  expectEverySecondCounted(j);

  // The ASCII PLY is loaded whole and tiled the same way.
  const std::string ascii = tmp("tiled_ascii.ply");
  r = tool(test_clouds::dataPath("bun_zipper.ply") + " --tile-size 0 --memory 0.01 -o " + ascii);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(pcl_ribbons::loadRibbonsPLY(ascii).graph.rows(), bunny.cloud->size());
}

TEST(PcdToRibbons, TiledRunRefusesWhatNeedsTheWholeCloudAndLeavesNothingOnBadInput)
{
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const std::string png = tmp("tiled.png"), ply = tmp("tiled_bad.ply"), vtp = tmp("tiled.vtp");
  for (const std::string& extra : { " --png " + png,
                                    " --lod 1 -o " + ply,
                                    " --frames " + tmp("f.pcd"),
                                    " --field curvature -o " + ply,
                                    " -o " + vtp }) {
    const ToolRun r = tool(input + " --tile-size 0.05" + extra);
    EXPECT_EQ(r.code, 2) << extra << ": " << r.err;
    EXPECT_NE(r.err.find("tile"), std::string::npos) << r.err;
  }
  EXPECT_FALSE(exists(png));
  EXPECT_FALSE(exists(ply));
  EXPECT_FALSE(exists(vtp));

  // A binary PCD cut short: a clear error, exit 4, no output, no temporary left.
  pcl::PointCloud<pcl::PointXYZ> cloud = *test_clouds::bunnyMesh().cloud;
  const std::string full = tmp("tiled_full.pcd"), cut = tmp("tiled_cut.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(full, cloud), 0);
  std::ifstream in(full, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::ofstream(cut, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  const ToolRun r = tool(cut + " --tile-size 0.05 -o " + ply + " --stats " + tmp("cut.json"));
  EXPECT_EQ(r.code, 4) << r.err;
  EXPECT_NE(r.err.find("truncated"), std::string::npos) << r.err;
  EXPECT_FALSE(exists(ply));

  // Tiles too small to count, and a cloud without a finite point: their own codes, no file.
  ToolRun t = tool(full + " --tile-size 1e-9 -o " + ply);
  EXPECT_EQ(t.code, 2) << t.err;
  EXPECT_NE(t.err.find("1e-09"), std::string::npos) << t.err;
  pcl::PointCloud<pcl::PointXYZ> none;
  none.push_back(pcl::PointXYZ(std::numeric_limits<float>::quiet_NaN(), 0.f, 0.f));
  none.push_back(pcl::PointXYZ(0.f, std::numeric_limits<float>::infinity(), 0.f));
  const std::string nan = tmp("tiled_nan.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(nan, none), 0);
  for (const char* size : { "0", "0.05" }) {
    t = tool(nan + " --tile-size " + size + " -o " + ply);
    EXPECT_EQ(t.code, 7) << size << ": " << t.err;
    EXPECT_NE(t.err.find("no finite point"), std::string::npos) << t.err;
  }
  EXPECT_FALSE(exists(ply));
}

TEST(PcdToRibbons, RibbonsInputDrawsAndMeasuresARibbonsFileAsItIs)
{
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const std::string ply = tmp("again.ply"), first = tmp("again1.json"), second = tmp("again2.json");
  const std::string svg = tmp("again.svg"), copy = tmp("again_copy.ply");
  ToolRun r = tool(input + " --seed 3 -o " + ply + " --stats " + first);
  ASSERT_EQ(r.code, 0) << r.err;
  r = tool(ply + " --ribbons-input --seed 3 --svg " + svg + " --stats " + second + " -o " + copy);
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream a(first), b(second);
  const auto ja = nlohmann::json::parse(a), jb = nlohmann::json::parse(b);
  for (const char* set : { "u", "v" })
    for (const char* k : { "ribbons", "weighted_mean_length", "turning_angle_deg_mean" })
      EXPECT_DOUBLE_EQ(ja[set][k].get<double>(), jb[set][k].get<double>()) << set << " " << k;
  EXPECT_DOUBLE_EQ(ja["uv_abs_cos_mean"].get<double>(), jb["uv_abs_cos_mean"].get<double>());
  EXPECT_EQ(ja["points"], jb["points"]);
  EXPECT_TRUE(exists(svg));
  // Written again, the same file.
  std::ifstream fa(ply, std::ios::binary), fb(copy, std::ios::binary);
  const std::string ba((std::istreambuf_iterator<char>(fa)), std::istreambuf_iterator<char>());
  const std::string bb((std::istreambuf_iterator<char>(fb)), std::istreambuf_iterator<char>());
  EXPECT_EQ(ba, bb);

  // What needs the input cloud is refused; a cloud is not a ribbons file.
  r = tool(ply + " --ribbons-input --frames " + tmp("again.pcd"));
  EXPECT_EQ(r.code, 2) << r.err;
  r = tool(input + " --ribbons-input --svg " + tmp("again2.svg"));
  EXPECT_EQ(r.code, 4) << r.err;
  EXPECT_NE(r.err.find("ribbon"), std::string::npos) << r.err;
}

namespace {

/** bun_zipper's vertices plus `offset`, as a binary PLY of double x, y, z. */
void
writeDoublePly(const std::string& path, const Eigen::Vector3d& offset)
{
  pcl::PointCloud<pcl::PointXYZ> bunny;
  ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), bunny), 0);
  std::ofstream out(path, std::ios::binary);
  out << "ply\nformat binary_little_endian 1.0\nelement vertex " << bunny.size()
      << "\nproperty double x\nproperty double y\nproperty double z\nend_header\n";
  for (const auto& p : bunny) {
    const double xyz[3] = { p.x + offset.x(), p.y + offset.y(), p.z + offset.z() };
    out.write(reinterpret_cast<const char*>(xyz), sizeof xyz);
  }
}

} // namespace

TEST(PcdToRibbons, DoublesFarFromTheOriginKeepTheirPrecision)
{
  // A survey's coordinates (UTM: hundreds of kilometres) as doubles: as floats the bunny's points
  // would be half a metre apart at best, and no point had a frame. Read relative to an origin
  // (the first point rounded), they give the ribbons of the bunny at zero, whole and tiled, and
  // every output says where they are.
  const Eigen::Vector3d offset(512345.678, 5123456.789, 123.4);
  const Eigen::Vector3d origin(512346.0, 5123457.0, 123.0); // bun_zipper's first point, rounded
  const std::string far = tmp("far_doubles.ply"), near = tmp("near_doubles.ply");
  writeDoublePly(far, offset);
  writeDoublePly(near, Eigen::Vector3d::Zero());
  for (const bool tiled : { false, true }) {
    SCOPED_TRACE(tiled ? "tiled" : "whole");
    const std::string extra = tiled ? " --tile-size 0.05" : "";
    const std::string far_ply = tmp("far_ribbons.ply"), far_json = tmp("far.json");
    const std::string near_ply = tmp("near_ribbons.ply"), near_json = tmp("near.json");
    const ToolRun a = tool(far + " -o " + far_ply + " --stats " + far_json + extra);
    ASSERT_EQ(a.code, 0) << a.err;
    const ToolRun b = tool(near + " -o " + near_ply + " --stats " + near_json + extra);
    ASSERT_EQ(b.code, 0) << b.err;
    nlohmann::json ja, jb;
    std::ifstream(far_json) >> ja;
    std::ifstream(near_json) >> jb;
    EXPECT_EQ(ja["origin"], nlohmann::json::array({ origin.x(), origin.y(), origin.z() }));
    EXPECT_EQ(jb["origin"], nlohmann::json::array({ 0.0, 0.0, 0.0 })); // near zero: not moved
    EXPECT_EQ(ja["valid_points"], jb["valid_points"]);
    for (const char* set : { "u", "v" }) {
      // The same cloud, its float coordinates rounded apart: about the same ribbons.
      const double ra = ja[set]["ribbons"].get<double>(), rb = jb[set]["ribbons"].get<double>();
      EXPECT_NEAR(ra, rb, 0.02 * rb) << set;
      EXPECT_NEAR(ja[set]["weighted_mean_length"].get<double>(),
                  jb[set]["weighted_mean_length"].get<double>(),
                  0.05 * jb[set]["weighted_mean_length"].get<double>())
        << set;
    }
    // The ribbons PLY holds the origin; its points plus it are the input's.
    const pcl_ribbons::RibbonFileContents c = pcl_ribbons::loadRibbonsPLY(far_ply);
    EXPECT_EQ(c.origin, origin);
    EXPECT_EQ(pcl_ribbons::loadRibbonsPLY(near_ply).origin, Eigen::Vector3d::Zero());
    pcl::PointCloud<pcl::PointXYZ> bunny;
    ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), bunny), 0);
    ASSERT_EQ(c.graph.rows(), bunny.size());
    double worst = 0.0;
    for (std::size_t node = 0; node < c.graph.size(); ++node) {
      const Eigen::Vector3d back = c.graph.xyz[node].cast<double>() + origin;
      const Eigen::Vector3d want =
        bunny[c.graph.row[node]].getVector3fMap().cast<double>() + offset;
      worst = std::max(worst, (back - want).cwiseAbs().maxCoeff());
    }
    EXPECT_LT(worst, 1e-6); // floats about 1 unit from zero: 1e-7 apart
  }
  // Read back as ribbons and written again, the origin stays.
  const std::string again = tmp("far_again.ply");
  const std::string kept = tmp("far_kept.ply");
  ASSERT_EQ(tool(far + " -o " + kept).code, 0);
  ASSERT_EQ(tool(kept + " --ribbons-input -o " + again).code, 0);
  EXPECT_EQ(pcl_ribbons::loadRibbonsPLY(again).origin, origin);
  // The frames PCD keeps the input's x, y, z (doubles, not moved).
  const std::string frames = tmp("far_frames.pcd");
  ASSERT_EQ(tool(far + " --frames " + frames).code, 0);
  pcl::PCLPointCloud2 back;
  ASSERT_EQ(pcl::io::loadPCDFile(frames, back), 0);
  double x0 = 0.0;
  for (const auto& f : back.fields)
    if (f.name == "x") {
      ASSERT_EQ(f.datatype, pcl::PCLPointField::FLOAT64);
      std::memcpy(&x0, back.data.data() + f.offset, sizeof x0);
    }
  pcl::PointCloud<pcl::PointXYZ> bunny;
  ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), bunny), 0);
  EXPECT_EQ(x0, bunny[0].x + offset.x());
}

TEST(PcdToRibbons, RepeatedPointsAreCountedOnceWholeAndTiled)
{
  // bun_zipper's vertices, then each again in a shuffled order, then a third time: the ribbons
  // of the bunny given once, whole and tiled, every repeat with its first row's frame.
  pcl::PointCloud<pcl::PointXYZ> bunny;
  ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), bunny), 0);
  pcl::PointCloud<pcl::PointXYZ> repeated = bunny;
  std::vector<std::size_t> shuffled(bunny.size());
  for (std::size_t i = 0; i < shuffled.size(); ++i)
    shuffled[i] = (i * 7919) % bunny.size(); // 7919 is prime: a permutation
  for (const std::size_t i : shuffled)
    repeated.push_back(bunny[i]);
  repeated += bunny;
  const std::string once = tmp("once.pcd"), thrice = tmp("thrice.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(once, bunny), 0);
  ASSERT_EQ(pcl::io::savePCDFileBinary(thrice, repeated), 0);
  for (const bool tiled : { false, true }) {
    SCOPED_TRACE(tiled ? "tiled" : "whole");
    const std::string extra = tiled ? " --tile-size 0.05" : "";
    const std::string a_ply = tmp("once_r.ply"), a_json = tmp("once.json");
    const std::string b_ply = tmp("thrice_r.ply"), b_json = tmp("thrice.json");
    ASSERT_EQ(tool(once + " -o " + a_ply + " --stats " + a_json + extra).code, 0);
    ASSERT_EQ(tool(thrice + " -o " + b_ply + " --stats " + b_json + extra).code, 0);
    nlohmann::json ja, jb;
    std::ifstream(a_json) >> ja;
    std::ifstream(b_json) >> jb;
    EXPECT_EQ(jb["points"].get<std::size_t>(), 3 * bunny.size());
    EXPECT_EQ(jb["duplicate_points"].get<std::size_t>(), 2 * bunny.size());
    EXPECT_EQ(ja["duplicate_points"].get<std::size_t>(), 0u);
    EXPECT_EQ(jb["valid_points"].get<std::size_t>(), 3 * ja["valid_points"].get<std::size_t>());
    for (const char* set : { "u", "v" })
      EXPECT_EQ(jb[set], ja[set]) << set; // the same ribbons: every figure
    const pcl_ribbons::RibbonFileContents a = pcl_ribbons::loadRibbonsPLY(a_ply),
                                          b = pcl_ribbons::loadRibbonsPLY(b_ply);
    ASSERT_EQ(b.graph.size(), a.graph.size());
    EXPECT_EQ(b.graph.xyz, a.graph.xyz);
    EXPECT_EQ(b.graph.normal, a.graph.normal);
    ASSERT_EQ(b.sets.size(), a.sets.size());
    for (std::size_t s = 0; s < a.sets.size(); ++s)
      EXPECT_EQ(b.sets[s].points, a.sets[s].points);
    for (std::size_t r = bunny.size(); r < repeated.size(); ++r) {
      const std::size_t first =
        r < 2 * bunny.size() ? shuffled[r - bunny.size()] : r - 2 * bunny.size();
      ASSERT_EQ(b.graph.node[r], b.graph.node[first]) << r;
    }
  }
}

TEST(PcdToRibbons, FloatsFarFromZeroAreSaidToBeRounded)
{
  // The survey of DoublesFarFromTheOriginKeepTheirPrecision saved as float: at y = 5,123,456 a
  // float's step is 0.5, several times the bunny's spacing once scaled to 15 m, so the points lie
  // on planes half a metre apart and the ribbons follow them. The tool cannot undo it; it says so
  // (and not that the planes are scan lines), and the stats give the ratio. As doubles the same
  // points are read relative to an origin and nothing is said.
  pcl::PointCloud<pcl::PointXYZ> bunny;
  ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), bunny), 0);
  const Eigen::Vector3d offset(512345.678, 5123456.789, 123.4);
  pcl::PointCloud<pcl::PointXYZ> rounded;
  for (const auto& p : bunny) {
    const Eigen::Vector3d q = 100.0 * p.getVector3fMap().cast<double>() + offset;
    rounded.push_back(pcl::PointXYZ(
      static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z())));
  }
  const std::string floats = tmp("far_floats.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(floats, rounded), 0);
  for (const std::string extra : { "", "--tile-size 5" }) {
    SCOPED_TRACE(extra);
    nlohmann::json j;
    const std::string said = toolReport(floats + " " + extra, j);
    const double step = j["float_step_over_spacing"].get<double>();
    std::printf("floats at y = 5.1e6: a float's step %.2f times the median spacing\n", step);
    EXPECT_GE(step, pcl_ribbons::float_step_warning);
    EXPECT_NE(said.find("rounded to it when stored as float"), std::string::npos) << said;
    EXPECT_EQ(said.find("along one line"), std::string::npos) << said;
  }
  const std::string doubles = tmp("far_doubles_100.pcd");
  {
    pcl::PCLPointCloud2 c =
      test_clouds::doubleXyzCloud(static_cast<std::uint32_t>(bunny.size()), 1, [&](std::size_t i) {
        return Eigen::Vector3d(100.0 * bunny[i].getVector3fMap().cast<double>() + offset);
      });
    ASSERT_EQ(pcl::io::savePCDFile(
                doubles, c, Eigen::Vector4f::Zero(), Eigen::Quaternionf::Identity(), true),
              0);
  }
  nlohmann::json j;
  const std::string said = toolReport(doubles, j);
  EXPECT_LT(j["float_step_over_spacing"].get<double>(), 0.01);
  EXPECT_EQ(said.find("stored as float"), std::string::npos) << said;
}

TEST(PcdToRibbons, NormalsTurnedTowardsTheOriginAreUsedWithoutTheirSigns)
{
  // bun_zipper with PCL's own normals (NormalEstimation, turned towards the origin): the shaded
  // picture showed whole regions lit from behind. The tool says it uses their directions only,
  // and the stats say so; chef.pcd's normals (outwards) keep their signs, and nothing is said.
  auto xyz = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), *xyz), 0);
  pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> ne(2);
  ne.setInputCloud(xyz);
  ne.setKSearch(12);
  pcl::PointCloud<pcl::Normal> normals;
  ne.compute(normals);
  pcl::PointCloud<pcl::PointNormal> with;
  pcl::concatenateFields(*xyz, normals, with);
  const std::string turned = tmp("bunny_pcl_normals.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(turned, with), 0);
  nlohmann::json a, b;
  const std::string said_a = toolReport(turned, a);
  const std::string said_b = toolReport(test_clouds::dataPath("chef.pcd"), b);
  EXPECT_FALSE(a["input_normals"]["signs_used"].get<bool>());
  EXPECT_GT(a["input_normals"]["opposite_pairs"].get<double>(), 0.01);
  EXPECT_NE(said_a.find("their signs are not"), std::string::npos) << said_a;
  EXPECT_TRUE(b["input_normals"]["signs_used"].get<bool>());
  EXPECT_EQ(said_b.find("their signs are not"), std::string::npos) << said_b;
}

TEST(PcdToRibbons, ScanLinesTooFarApartAreCountedAndTheToolSaysWhatToDo)
{
  // The bunny scanned in lines 16 spacings apart: most frames come from one line (their normals
  // the range noise's); the stats count them, whole and tiled alike, and the tool (and the
  // viewer) names the remedy, after which they are few and it says nothing.
  const std::string mesh = test_clouds::dataPath("bun_zipper.ply");
  const std::string cloud = tmp("far_lines.pcd");
  ASSERT_EQ(
    pcl::io::savePCDFileBinary(cloud, *quality_clouds::singleViewScan(mesh, 520, 1e-4f, 7, 16)), 0);
  nlohmann::json whole, tiled, wider;
  const std::string said = toolReport(cloud, whole);
  toolReport(cloud + " --tile-size 0.05", tiled);
  const std::string said_wider = toolReport(cloud + " --wide-k 64", wider);
  const auto linear = whole["linear_neighbourhoods"].get<std::size_t>();
  std::printf("lines 16 apart: %zu of %zu along one line (64 nearest: %zu)\n",
              linear,
              whole["valid_points"].get<std::size_t>(),
              wider["linear_neighbourhoods"].get<std::size_t>());
  EXPECT_GT(static_cast<double>(linear),
            pcl_ribbons::linear_warning_share * whole["valid_points"].get<double>());
  EXPECT_EQ(tiled["linear_neighbourhoods"].get<std::size_t>(), linear);
  EXPECT_NE(said.find("along one line only"), std::string::npos) << said;
  EXPECT_NE(said.find("--wide-k 64"), std::string::npos) << said;
  EXPECT_LT(wider["linear_neighbourhoods"].get<double>(), 0.1 * linear);
  EXPECT_EQ(said_wider.find("along one line"), std::string::npos) << said_wider;
  // The viewer says it too, as it starts.
  const std::string viewer_out = tmp("far_lines_viewer.txt");
  const std::string viewer = std::string(RIBBONS_VIEWER) + " " + cloud +
                             " --size 160x120 --exit >" + viewer_out + " 2>/dev/null";
  ASSERT_EQ(std::system(viewer.c_str()), 0) << viewer;
  const std::string viewer_said = fileText(viewer_out);
  EXPECT_NE(viewer_said.find("along one line only"), std::string::npos) << viewer_said;
}

TEST(PcdToRibbons, StraysHaveNoFrameUnlessKept)
{
  // 100k points at random on bun_zipper's faces and 1% as many at random in their box (dust,
  // flying pixels): the strays' ribbons drew wide black wedges across the picture. By default
  // most strays have no frame and no surface point loses its own; the tool says how many, and
  // --keep-strays frames every point. Measured: 891 of the 1,000 strays, no surface point.
  const std::size_t surface = 100000;
  const auto cloud = quality_clouds::withStrays(
    *quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), surface), 0.01);
  const std::string input = tmp("dust.pcd"), frames = tmp("dust_frames.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(input, *cloud), 0);
  for (const bool keep : { false, true }) {
    nlohmann::json j;
    const std::string report =
      toolReport(input + (keep ? " --keep-strays" : "") + " --frames " + frames, j);
    EXPECT_EQ(j["parameters"]["keep_strays"], keep);
    pcl::PointCloud<pcl_ribbons::RibbonFrame> out;
    ASSERT_EQ(pcl::io::loadPCDFile(frames, out), 0);
    ASSERT_EQ(out.size(), cloud->size());
    std::size_t strays_out = 0, surface_out = 0;
    for (std::size_t i = 0; i < out.size(); ++i)
      (i < surface ? surface_out : strays_out) += out[i].valid ? 0 : 1;
    std::printf("%s: %zu of %zu strays without a frame, %zu surface points\n",
                keep ? "--keep-strays" : "default",
                strays_out,
                surface / 100,
                surface_out);
    EXPECT_EQ(j["strays"].get<std::size_t>(), strays_out + surface_out);
    EXPECT_EQ(surface_out, 0u);
    const bool said = report.find("strays") != std::string::npos;
    if (keep) {
      EXPECT_EQ(strays_out, 0u);
      EXPECT_FALSE(said) << report;
    }
    else {
      EXPECT_GE(strays_out, surface / 100 * 3 / 4);
      EXPECT_TRUE(said) << report;
      EXPECT_NE(report.find("--keep-strays"), std::string::npos) << report;
    }
  }
  // The viewer says it too, as it starts, and --keep-strays works there as well.
  for (const bool keep : { false, true }) {
    const std::string viewer_out = tmp("dust_viewer.txt");
    const std::string viewer = std::string(RIBBONS_VIEWER) + " " + input +
                               (keep ? " --keep-strays" : "") + " --size 160x120 --exit >" +
                               viewer_out + " 2>/dev/null";
    ASSERT_EQ(std::system(viewer.c_str()), 0) << viewer;
    const std::string viewer_said = fileText(viewer_out);
    EXPECT_EQ(viewer_said.find("strays") != std::string::npos, !keep) << viewer_said;
  }
}

TEST(PcdToRibbons, MisregisteredScansAreSaid)
{
  // Overlapping scans left 3 spacings apart: the tool says so (and how far), whole and in tiles,
  // and the stats hold the share; the registered scans are said nothing.
  const std::string mesh = test_clouds::dataPath("bun_zipper.ply");
  for (const auto& [offset, tiled] :
       std::vector<std::pair<float, bool>>{ { 3.f, false }, { 3.f, true }, { 0.f, false } }) {
    const std::string input = tmp("views.pcd");
    ASSERT_EQ(
      pcl::io::savePCDFileBinary(input, *quality_clouds::misregisteredViews(mesh, 4, offset)), 0);
    nlohmann::json j;
    const std::string report = toolReport(input + (tiled ? " --tile-size 0.05" : ""), j);
    const double share = j["two_layers"]["share"].get<double>();
    const bool said = report.find("two surfaces") != std::string::npos;
    if (offset > 0.f) {
      EXPECT_GT(share, 0.06);
      EXPECT_TRUE(said) << report;
      EXPECT_NE(report.find("register"), std::string::npos) << report;
    }
    else {
      EXPECT_LT(share, 0.005);
      EXPECT_FALSE(said) << report;
    }
  }
}

TEST(PcdToRibbons, DepthStepsAreMendedAndSaid)
{
  // A scan whose depths come in steps of three spacings: the tool mends them (and says so), whole
  // and in tiles alike, unless --keep-depth-steps; the sensor's axis is the file's VIEWPOINT
  // orientation, read by the whole load (binary), by the tiles' file reader and from an ASCII
  // file loaded whole; a scan without steps is said nothing.
  const std::string mesh = test_clouds::dataPath("bun_zipper.ply");
  const auto scan = quality_clouds::quantisedSingleViewScan(mesh);
  const std::string input = tmp("steps.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(input, *scan), 0);
  const auto run = [&](const std::string& args, std::size_t& mended, double& share) {
    nlohmann::json j;
    const std::string report = toolReport(args, j);
    mended = j["depth_steps"]["mended"].get<std::size_t>();
    share = j["depth_steps"]["share"].get<double>();
    return report.find("the depths come in steps") != std::string::npos;
  };
  std::size_t whole = 0, tiled = 0, kept = 0, turned = 0;
  double share = 0.0, tiled_share = 0.0, kept_share = 0.0, turned_share = 0.0;
  EXPECT_TRUE(run(input, whole, share));
  EXPECT_GT(whole, scan->size() / 2);
  EXPECT_GT(share, 0.5);
  EXPECT_TRUE(run(input + " --tile-size 0.05", tiled, tiled_share));
  EXPECT_LT(std::abs(double(tiled) - double(whole)), 0.01 * double(whole));
  EXPECT_LT(std::abs(tiled_share - share), 0.03); // sampled over the cloud before the tiles
  EXPECT_FALSE(run(input + " --keep-depth-steps", kept, kept_share));
  EXPECT_EQ(kept, 0u);
  EXPECT_FALSE(run(input + " --keep-depth-steps --tile-size 0.05", kept, kept_share));
  EXPECT_EQ(kept, 0u);

  const Eigen::Quaternionf turn(
    Eigen::AngleAxisf(0.7f, Eigen::Vector3f(1.f, 2.f, 0.5f).normalized()));
  pcl::PointCloud<pcl::PointXYZ> seen;
  for (const auto& p : *scan) {
    const Eigen::Vector3f q = turn * p.getVector3fMap();
    seen.push_back(pcl::PointXYZ(q.x(), q.y(), q.z()));
  }
  seen.sensor_orientation_ = turn;
  const std::string binary = tmp("steps_turned.pcd"), ascii = tmp("steps_turned_ascii.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(binary, seen), 0);
  ASSERT_EQ(pcl::io::savePCDFileASCII(ascii, seen), 0);
  for (const std::string& args :
       { binary, binary + " --tile-size 0.05", ascii + " --tile-size 0.05" }) {
    EXPECT_TRUE(run(args, turned, turned_share)) << args;
    EXPECT_GT(turned, whole * 9 / 10) << args;
  }

  const std::string clean = tmp("no_steps.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(clean, *quality_clouds::singleViewScan(mesh)), 0);
  EXPECT_FALSE(run(clean, kept, kept_share));
  EXPECT_EQ(kept, 0u);
  EXPECT_LT(kept_share, 0.01);
}

TEST(PcdToRibbons, RemoveOutliersTakesOutWhatPclsStatisticalFilterDoes)
{
  // bun_zipper's vertices and a tenth as many points at random in their box (flying pixels).
  // --remove-outliers 1 takes out the points PCL's StatisticalOutlierRemoval (mean_k = k,
  // multiplier 1) does, nearly all of them strays; they get no frame, the rows stay.
  pcl::PointCloud<pcl::PointXYZ> vertices;
  ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), vertices), 0);
  const std::size_t surface = vertices.size();
  const pcl::PointCloud<pcl::PointXYZ> cloud = *quality_clouds::withStrays(vertices, 0.1);
  ASSERT_EQ(cloud.size(), surface + surface / 10);
  const std::string input = tmp("strays.pcd"), frames = tmp("strays_frames.pcd"),
                    stats = tmp("strays.json");
  ASSERT_EQ(pcl::io::savePCDFileBinary(input, cloud), 0);
  // --keep-strays: the estimation's own stray rule would take out a few more.
  const ToolRun r =
    tool(input + " --remove-outliers 1 --keep-strays --frames " + frames + " --stats " + stats);
  ASSERT_EQ(r.code, 0) << r.err;
  nlohmann::json j;
  std::ifstream(stats) >> j;
  EXPECT_EQ(j["parameters"]["remove_outliers"], 1.0);
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
  sor.setInputCloud(cloud.makeShared());
  sor.setMeanK(12);
  sor.setStddevMulThresh(1.0);
  pcl::Indices kept;
  sor.filter(kept);
  const std::size_t pcl_removed = cloud.size() - kept.size();
  EXPECT_EQ(j["outliers_removed"].get<std::size_t>(), pcl_removed);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> out;
  ASSERT_EQ(pcl::io::loadPCDFile(frames, out), 0);
  ASSERT_EQ(out.size(), cloud.size());
  std::size_t strays_out = 0, surface_out = 0;
  std::vector<std::uint8_t> kept_by_pcl(cloud.size(), 0);
  for (const auto k : kept)
    kept_by_pcl[static_cast<std::size_t>(k)] = 1;
  std::size_t disagree = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    (i < surface ? surface_out : strays_out) += out[i].valid ? 0 : 1;
    disagree += (out[i].valid != 0) != (kept_by_pcl[i] != 0) ? 1 : 0;
  }
  std::printf("strays: %zu of %zu taken out; surface points without a frame: %zu of %zu\n",
              strays_out,
              surface / 10,
              surface_out,
              surface);
  EXPECT_GE(strays_out, surface / 10 * 8 / 10);
  EXPECT_LE(surface_out, surface / 200);
  EXPECT_EQ(disagree, 0u); // the same rows as PCL's filter
  // 0 (the default) keeps every point.
  const std::string ribbons = tmp("strays.ply");
  ASSERT_EQ(tool(input + " -o " + ribbons + " --stats " + stats).code, 0);
  std::ifstream(stats) >> j;
  EXPECT_EQ(j["outliers_removed"], 0);
  // Ribbons made already have no cloud to filter: refused with the reason, nothing written.
  const std::string again = tmp("strays_again.ply");
  const ToolRun refused = tool(ribbons + " --ribbons-input --remove-outliers 1 -o " + again);
  EXPECT_EQ(refused.code, 2);
  EXPECT_NE(refused.err.find("--remove-outliers filters a cloud"), std::string::npos)
    << refused.err;
  EXPECT_FALSE(exists(again));
}
