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
#include "temp_dir.h"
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
  const TempDir scratch;
  const std::string err_file = scratch.path("stderr.txt");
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
  const TempDir scratch;
  const std::string json = scratch.path("stats.json"), out = scratch.path("stdout.txt");
  const std::string cmd =
    std::string(PCD_TO_RIBBONS) + " " + args + " --stats " + json + " >" + out + " 2>/dev/null";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream(json) >> stats;
  return fileText(out);
}

/** A run of the viewer that starts, shows one frame and ends: its command, status and stdout. */
struct ViewerRun
{
  std::string cmd;
  int status;
  std::string said;
};

ViewerRun
viewer(const std::string& args)
{
  const TempDir scratch;
  const std::string out = scratch.path("stdout.txt");
  ViewerRun r;
  r.cmd =
    std::string(RIBBONS_VIEWER) + " " + args + " --size 160x120 --exit >" + out + " 2>/dev/null";
  r.status = std::system(r.cmd.c_str());
  r.said = fileText(out);
  return r;
}

bool
exists(const std::string& path)
{
  struct stat st;
  return ::stat(path.c_str(), &st) == 0;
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
  const TempDir dir;
  const std::string ply = dir.path("e2e.ply"), frames = dir.path("e2e.pcd"),
                    png = dir.path("e2e.png"), svg = dir.path("e2e.svg"),
                    stats = dir.path("e2e.json");
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const ToolRun r = tool(input + " --seed 9 --threads 2 -o " + ply + " --frames " + frames +
                         " --png " + png + " --svg " + svg + " --stats " + stats);
  ASSERT_EQ(r.code, 0) << r.err;

  // The library, same input and seed.
  const auto bunny = test_clouds::bunnyMesh();
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(bunny.cloud);
  editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.links.seed = 9; });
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
  // One piece names the estimation's stages; their seconds lie inside "estimation".
  const auto& stages = j["timings_s"]["estimation_stages"];
  ASSERT_TRUE(stages.is_object());
  EXPECT_TRUE(stages.contains("neighbours"));
  EXPECT_TRUE(stages.contains("frames"));
  double staged = 0.0;
  for (const auto& s : stages.items())
    staged += s.value().get<double>();
  EXPECT_LE(staged, j["timings_s"]["estimation"].get<double>());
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

namespace {

/** milk.pcd with every option the stats record set to other than its default. */
const std::string every_option =
  " --seed 5 -k 14 --wide-k 20 --one-sided-links --ribbons both --lod 1 --style cross --wmax 0.8 "
  "--tau 0.2 --spacing 5 --field curvature --remove-outliers 2 ";

/** The run of milk.pcd with every_option: its stats. */
void
runWithEveryOption(const TempDir& dir, nlohmann::json& j)
{
  const std::string first = dir.path("repeat1.json");
  ASSERT_EQ(tool(test_clouds::dataPath("milk.pcd") + every_option + "--stats " + first).code, 0);
  std::ifstream in(first);
  j = nlohmann::json::parse(in);
}

} // namespace

TEST(PcdToRibbons, TheRecordedParametersRepeatTheRun)
{
  const TempDir dir;
  nlohmann::json first;
  ASSERT_NO_FATAL_FAILURE(runWithEveryOption(dir, first));
  const nlohmann::json& j = first;
  const std::string second = dir.path("repeat2.json");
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
}

TEST(PcdToRibbons, WideKReachesTheEstimation)
{
  // Without --wide-k the default (32) gives other ribbons than --wide-k 20.
  const TempDir dir;
  nlohmann::json first;
  ASSERT_NO_FATAL_FAILURE(runWithEveryOption(dir, first));
  const nlohmann::json& j = first;
  const std::string third = dir.path("repeat3.json");
  ASSERT_EQ(tool(test_clouds::dataPath("milk.pcd") +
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
  const TempDir dir;
  const std::string stats = dir.path("one_sided.json");
  const ToolRun r = tool(test_clouds::dataPath("bun_zipper.ply") +
                         " --one-sided-links --ribbons u --seed 9 --stats " + stats);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto bunny = test_clouds::bunnyMesh();
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(bunny.cloud);
  editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.links.seed = 9; });
  editParams(est, [&](pcl_ribbons::EstimationParams& p) { p.links.mutual_links = false; });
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
  const TempDir dir;
  const std::string input = test_clouds::dataPath("milk.pcd");
  const std::string given = dir.path("vp_given.pcd"), sensor = dir.path("vp_sensor.pcd"),
                    none = dir.path("vp_none.pcd");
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
  const TempDir dir;
  const std::string vtp = dir.path("one.vtp");
  const ToolRun r = tool(test_clouds::dataPath("milk.pcd") + " --ribbons u -o " + vtp);
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream in(vtp, std::ios::binary);
  std::string head(200, '\0');
  in.read(&head[0], 200);
  EXPECT_NE(head.find("<VTKFile type=\"PolyData\""), std::string::npos) << head;
  EXPECT_NE(head.find("vtkLZ4DataCompressor"), std::string::npos) << head;
}

TEST(PcdToRibbons, FieldCurvatureWritesPrincipalCurvatures)
{
  // --field curvature: k1 and k2 in the frames PCD (finite where there is a frame) and the VTP.
  const TempDir dir;
  const std::string frames = dir.path("field_frames.pcd"), vtp = dir.path("field.vtp");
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
}

TEST(PcdToRibbons, FieldCurvatureInTilesFollowsTheOnePiecesField)
{
  // Each tile smooths the field over its core and halo: where the tiles are wider than the
  // smoothing's reach, u is the one piece's.
  const TempDir dir;
  const std::string whole = dir.path("field_whole.ply"), tiled = dir.path("field_tiled.ply"),
                    stats = dir.path("field_tiled.json");
  const std::string input = test_clouds::dataPath("bun_zipper.ply") + " --field curvature";
  ToolRun r = tool(input + " -o " + whole);
  ASSERT_EQ(r.code, 0) << r.err;
  r = tool(input + " --tile-size 0.05 -o " + tiled + " --stats " + stats);
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream js(stats);
  EXPECT_GE(nlohmann::json::parse(js)["tiles"]["tiles"].get<int>(), 8);
  const pcl_ribbons::RibbonFileContents a = pcl_ribbons::loadRibbonsPLY(whole);
  const pcl_ribbons::RibbonFileContents b = pcl_ribbons::loadRibbonsPLY(tiled);
  ASSERT_EQ(a.graph.rows(), b.graph.rows());
  std::size_t framed = 0, along = 0;
  for (std::size_t row = 0; row < a.graph.rows(); ++row) {
    const auto p = a.graph.node[row], q = b.graph.node[row];
    if (p < 0 || q < 0 || !a.graph.valid[p] || !b.graph.valid[q])
      continue;
    ++framed;
    along += std::abs(a.graph.u[p].dot(b.graph.u[q])) > std::cos(10.0 * M_PI / 180.0);
  }
  EXPECT_GT(framed, 35000u);
  EXPECT_GT(static_cast<double>(along), 0.97 * static_cast<double>(framed));
}

TEST(PcdToRibbons, FieldInputFollowsTheFilesDirections)
{
  // --field input: the file's dir_x dir_y dir_z, here 30 degrees off the circles of a cylinder.
  const TempDir dir;
  const std::string cloud = dir.path("helix.pcd"), helix_frames = dir.path("helix_frames.pcd");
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
}

TEST(PcdToRibbons, FieldInputWithoutTheFieldsIsRefused)
{
  // A sentence that names them, exit 2, nothing written.
  const TempDir dir;
  const std::string nothing = dir.path("no_field.pcd");
  const ToolRun bad =
    tool(test_clouds::dataPath("milk.pcd") + " --field input --frames " + nothing);
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("dir_x"), std::string::npos) << bad.err;
  EXPECT_FALSE(exists(nothing));
}

TEST(PcdToRibbons, FramesKeepTheViewpoint)
{
  const TempDir dir;
  const std::string input = dir.path("vp_in.pcd"), out = dir.path("vp_out.pcd");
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
}

TEST(PcdToRibbons, OutputHasALongName)
{
  const TempDir dir;
  EXPECT_EQ(
    tool(test_clouds::dataPath("bunny.pcd") + " --output " + dir.path("long_output.ply")).code, 0);
  EXPECT_TRUE(exists(dir.path("long_output.ply")));
}

namespace {

/** A bad run: its code, a message naming the problem, and no output file left behind. */
void
expectRefused(const std::string& args,
              int code,
              const std::string& message,
              const std::string& env = "")
{
  const TempDir scratch;
  const std::string out = scratch.path("refused.ply"), stats = scratch.path("refused.json");
  const ToolRun r = tool(args + " -o " + out + " --stats " + stats, env);
  EXPECT_EQ(r.code, code) << args << ": " << r.err;
  EXPECT_NE(r.err.find(message), std::string::npos) << args << ": " << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << "one sentence: " << r.err;
  EXPECT_FALSE(exists(out)) << args;
  EXPECT_FALSE(exists(stats)) << args;
}

/** `text` written to the file `name` in the test's directory: its path. */
std::string
writeFile(const TempDir& dir, const std::string& name, const std::string& text)
{
  const std::string p = dir.path(name);
  std::ofstream(p) << text;
  return p;
}

} // namespace

TEST(PcdToRibbons, BadInputIsRefusedWithItsOwnMessageAndCode)
{
  const TempDir dir;
  const std::string bunny = test_clouds::dataPath("bunny.pcd");
  expectRefused("/nonexistent/cloud.pcd", 3, "there is no such file");
  expectRefused(writeFile(dir, "garbage.pcd", "this is not a point cloud\n"), 4, "unknown line");
  expectRefused(
    writeFile(dir, "garbage.ply", "ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n"),
    4,
    "");
  {
    std::ifstream car(test_clouds::dataPath("car6.pcd"), std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(car)), std::istreambuf_iterator<char>());
    expectRefused(
      writeFile(dir, "truncated.pcd", bytes.substr(0, bytes.size() / 2)), 4, "does not fit");
  }
  expectRefused(
    writeFile(dir, "cloud.xyz", "1 2 3\n"), 5, "clouds are read from .pcd and .ply files");
  expectRefused(writeFile(dir,
                          "empty.pcd",
                          "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\n"
                          "HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n"),
                6,
                "holds no points");
  expectRefused(writeFile(dir,
                          "nan.pcd",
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
  expectRefused(bunny + " --png " + dir.path("nodisplay.png"), 11, "no display", "env -u DISPLAY");
  expectRefused(bunny + " --style watercolour", 2, "--style");
  expectRefused(bunny + " --no-such-option", 2, "");
}

namespace {

/** The viewer's screenshot of `args` in cross-hatching at 320 x 240: the command's status. */
int
viewerScreenshot(const std::string& args, const std::string& png)
{
  const std::string cmd = std::string(RIBBONS_VIEWER) + " " + args +
                          " --style cross --size 320x240 --screenshot " + png +
                          " --exit >/dev/null 2>&1";
  return std::system(cmd.c_str());
}

} // namespace

TEST(RibbonsViewer, StartsRendersAFrameAndExits)
{
  const TempDir dir;
  const std::string png = dir.path("viewer.png");
  ASSERT_EQ(viewerScreenshot(test_clouds::dataPath("bunny.pcd"), png), 0);
  ASSERT_TRUE(exists(png));
  std::ifstream f(png, std::ios::binary);
  char magic[4] = { 0 };
  f.read(magic, 4);
  EXPECT_EQ(std::string(magic + 1, 3), "PNG");
}

TEST(RibbonsViewer, ShowsARibbonsFileAsThePictureOfItsCloud)
{
  // A ribbons file (pcd_to_ribbons -o) shown as it is: the same picture as from the cloud.
  const TempDir dir;
  const std::string png = dir.path("viewer.png");
  ASSERT_EQ(viewerScreenshot(test_clouds::dataPath("bunny.pcd"), png), 0);
  const std::string ply = dir.path("viewer.ply"), again = dir.path("viewer_again.png");
  ASSERT_EQ(tool(test_clouds::dataPath("bunny.pcd") + " -o " + ply).code, 0);
  ASSERT_EQ(viewerScreenshot(ply + " --ribbons-input", again), 0);
  std::ifstream a(png, std::ios::binary), b(again, std::ios::binary);
  const std::string pa((std::istreambuf_iterator<char>(a)), std::istreambuf_iterator<char>());
  const std::string pb((std::istreambuf_iterator<char>(b)), std::istreambuf_iterator<char>());
  EXPECT_EQ(pa, pb);
}

TEST(RibbonsViewer, ACloudGivenAsARibbonsFileIsRefusedAsTheToolRefusesIt)
{
  // With the tool's code and sentence (unknown extension), not as an unreadable file.
  const std::string wrong = std::string(RIBBONS_VIEWER) + " " + test_clouds::dataPath("bunny.pcd") +
                            " --ribbons-input --exit";
  const int refused = std::system((wrong + " >/dev/null 2>&1").c_str());
  EXPECT_TRUE(WIFEXITED(refused));
  EXPECT_EQ(WEXITSTATUS(refused), 5);
  EXPECT_EQ(tool(test_clouds::dataPath("bunny.pcd") + " --ribbons-input").code, 5);
}

TEST(RibbonsViewer, WithoutADisplayItSaysSoAndFailsCleanly)
{
  const std::string none = "env -u DISPLAY " + std::string(RIBBONS_VIEWER) + " " +
                           test_clouds::dataPath("bunny.pcd") + " --exit >/dev/null 2>&1";
  const int status = std::system(none.c_str());
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 11);
}

#include <pcl_ribbons/ribbon_decimator.h>

TEST(PcdToRibbons, LodDrawsAndWritesTheDecimatedRibbons)
{
  const TempDir dir;
  const std::string ply = dir.path("lod.ply"), stats = dir.path("lod.json"),
                    svg = dir.path("lod.svg");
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
}

TEST(PcdToRibbons, LodBeyondTheLevelsIsRefused)
{
  expectRefused(test_clouds::dataPath("bunny.pcd") + " --lod 9", 2, "--lod: Value 9 not in range");
}

/**
 * The ribbons file of `input` in one piece and with tiles larger than the cloud, and the tiled
 * run's statistics.
 */
std::pair<std::string, std::string>
wholeAndOneTile(const TempDir& dir, const std::string& input, nlohmann::json& j)
{
  const std::string whole = dir.path("whole.ply"), tiled = dir.path("one_tile.ply"),
                    stats = dir.path("one_tile.json");
  ToolRun r = tool(input + " -o " + whole);
  EXPECT_EQ(r.code, 0) << r.err;
  r = tool(input + " --tile-size 1000 -o " + tiled + " --stats " + stats);
  EXPECT_EQ(r.code, 0) << r.err;
  std::ifstream js(stats);
  j = nlohmann::json::parse(js);
  return { fileText(whole), fileText(tiled) };
}

TEST(PcdToRibbons, OneTileWritesTheOnePiecesBytes)
{
  // The whole cloud is one tile: the same stage list with the whole cloud's scope. Strays, a
  // repeated point and a NaN row, all of which a tile's own order and medians would treat
  // otherwise.
  const TempDir dir;
  auto cloud = quality_clouds::withStrays(
    *quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), 30000, 4), 0.01);
  cloud->push_back((*cloud)[17]);
  cloud->push_back(pcl::PointXYZ(std::numeric_limits<float>::quiet_NaN(), 0.f, 0.f));
  const std::string input = dir.path("dusty.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(input, *cloud), 0);
  nlohmann::json j;
  const auto [whole, tiled] = wholeAndOneTile(dir, input, j);
  EXPECT_EQ(j["tiles"]["tiles"].get<int>(), 1);
  EXPECT_GT(j["strays"].get<int>(), 0);
  EXPECT_FALSE(whole.empty());
  EXPECT_TRUE(whole == tiled) << "one tile wrote other ribbons than one piece";
}

TEST(PcdToRibbons, OneTileMendsDepthStepsAsOnePieceDoes)
{
  const TempDir dir;
  const auto scan =
    quality_clouds::quantisedSingleViewScan(test_clouds::dataPath("bun_zipper.ply"));
  const std::string input = dir.path("quantised.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(input, *scan), 0);
  nlohmann::json j;
  const auto [whole, tiled] = wholeAndOneTile(dir, input, j);
  EXPECT_EQ(j["tiles"]["tiles"].get<int>(), 1);
  EXPECT_GT(j["depth_steps"]["mended"].get<int>(), 0);
  EXPECT_FALSE(whole.empty());
  EXPECT_TRUE(whole == tiled) << "one tile wrote other ribbons than one piece";
}

TEST(PcdToRibbons, ARangeScanIsReadOnItsGrid)
{
  // bun000.ply: a Stanford range scan, its obj_info num_cols x num_rows the range grid's cells
  // (512 x 400), not its 40,256 vertices.
  const TempDir dir;
  nlohmann::json j;
  toolReport(test_clouds::dataPath("bun000.ply") + " -o " + dir.path("scan.ply"), j);
  EXPECT_EQ(j["points"].get<long long>(), 512 * 400) << j.dump();
  EXPECT_GT(j["valid_points"].get<long long>(), 40000) << j.dump();
}

TEST(PcdToRibbons, TheStatsRecordThePicturesCamera)
{
  const TempDir dir;
  nlohmann::json j;
  toolReport(test_clouds::dataPath("bun_zipper.ply") + " --svg " + dir.path("p.svg") +
               " --size 400x300 --azimuth 30",
             j);
  ASSERT_TRUE(j.contains("camera"));
  const auto& c = j["camera"];
  const Eigen::Vector3d eye(c["eye"][0], c["eye"][1], c["eye"][2]);
  const Eigen::Vector3d focal(c["focal"][0], c["focal"][1], c["focal"][2]);
  const Eigen::Vector3d up(c["up"][0], c["up"][1], c["up"][2]);
  EXPECT_GT((eye - focal).norm(), 0.05); // the bunny is 0.15 across
  EXPECT_NEAR(up.norm(), 1.0, 1e-5);
  EXPECT_NEAR(std::abs(up.dot((eye - focal).normalized())), 0.0, 1e-4);
  EXPECT_GT(c["view_angle_deg"].get<double>(), 0.0);
  EXPECT_EQ(c["size"][0].get<int>(), 400);
  EXPECT_EQ(c["size"][1].get<int>(), 300);
}

TEST(PcdToRibbons, WithoutAPictureTheStatsHaveNoCamera)
{
  nlohmann::json j;
  toolReport(test_clouds::dataPath("bun_zipper.ply"), j);
  EXPECT_FALSE(j.contains("camera"));
}

TEST(PcdToRibbons, ARunThatNeedsMoreThanItsMemoryTilesItself)
{
  const TempDir dir;
  const std::string out = dir.path("auto.ply");
  nlohmann::json j;
  const std::string said =
    toolReport(test_clouds::dataPath("bun_zipper.ply") + " --memory 0.01 -o " + out, j);
  EXPECT_NE(said.find("in tiles (--tile-size 0)"), std::string::npos) << said;
  EXPECT_TRUE(j["parameters"]["automatic_tiles"].get<bool>());
  ASSERT_TRUE(j.contains("tiles"));
  EXPECT_GT(j["tiles"]["tiles"].get<int>(), 1);
  const pcl_ribbons::RibbonFileContents c = pcl_ribbons::loadRibbonsPLY(out);
  EXPECT_EQ(c.graph.rows(), 35947u);
  EXPECT_EQ(c.sets.size(), 2u);
}

TEST(PcdToRibbons, ARunWithARadiusStaysInOnePiece)
{
  // The tiles' memory model was measured for k nearest: a radius search never tiles itself.
  const TempDir dir;
  nlohmann::json j;
  const std::string said =
    toolReport(test_clouds::dataPath("bun_zipper.ply") + " --memory 0.01 --svg " +
                 dir.path("p.svg") + " --radius 0.003",
               j);
  EXPECT_EQ(said.find("in tiles"), std::string::npos) << said;
  EXPECT_FALSE(j.contains("tiles"));
}

TEST(PcdToRibbons, ARunWithinItsMemoryStaysInOnePiece)
{
  const TempDir dir;
  nlohmann::json j;
  const std::string said =
    toolReport(test_clouds::dataPath("bun_zipper.ply") + " -o " + dir.path("one.ply"), j);
  EXPECT_EQ(said.find("in tiles"), std::string::npos) << said;
  EXPECT_FALSE(j.contains("tiles"));
}

TEST(PcdToRibbons, TiledFramesAreTheOnePiecesFrames)
{
  // A tile's halo gives each of its points the one piece's neighbours, so its H_p and its normal
  // are the one piece's (the normal up to the sign Alg. 1 carries in from where it starts).
  const TempDir dir;
  const std::string whole = dir.path("frames_whole.pcd"), tiled = dir.path("frames_tiled.pcd"),
                    stats = dir.path("frames_tiled.json");
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  ToolRun r = tool(input + " --frames " + whole);
  ASSERT_EQ(r.code, 0) << r.err;
  r = tool(input + " --tile-size 0.03 --frames " + tiled + " --stats " + stats);
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream js(stats);
  EXPECT_GE(nlohmann::json::parse(js)["tiles"]["tiles"].get<int>(), 8);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> a, b;
  pcl::PointCloud<pcl::PointXYZ> pa, pb;
  ASSERT_EQ(pcl::io::loadPCDFile(whole, a), 0);
  ASSERT_EQ(pcl::io::loadPCDFile(tiled, b), 0);
  ASSERT_EQ(pcl::io::loadPCDFile(whole, pa), 0);
  ASSERT_EQ(pcl::io::loadPCDFile(tiled, pb), 0);
  ASSERT_EQ(a.size(), b.size());
  std::size_t framed = 0, same = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(pa[i].getVector3fMap(), pb[i].getVector3fMap()) << i;
    EXPECT_EQ(a[i].valid, b[i].valid) << i;
    if (!a[i].valid || !b[i].valid)
      continue;
    ++framed;
    same += a[i].scale == b[i].scale &&
            std::abs(a[i].getNormalVector3fMap().dot(b[i].getNormalVector3fMap())) > 0.99999f;
  }
  EXPECT_GT(framed, 35000u);
  EXPECT_EQ(same, framed);
}

TEST(PcdToRibbons, TiledRunWritesRibbonsThatLoadBackTheSameForAnyThreadCount)
{
  // A binary PCD (read a block at a time) of bun_zipper's vertices, three times over with a
  // small offset.
  const TempDir dir;
  const auto bunny = test_clouds::bunnyMesh();
  pcl::PointCloud<pcl::PointXYZ> cloud;
  for (int copy = 0; copy < 3; ++copy)
    for (const auto& p : *bunny.cloud)
      cloud.push_back(pcl::PointXYZ(p.x + 0.2f * copy, p.y, p.z));
  cloud.push_back(pcl::PointXYZ(std::numeric_limits<float>::quiet_NaN(), 0.f, 0.f));
  const std::string input = dir.path("tiled_in.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(input, cloud), 0);
  const std::string one = dir.path("tiled1.ply"), two = dir.path("tiled2.ply"),
                    stats = dir.path("tiled.json");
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
  EXPECT_FALSE(j["timings_s"].contains("estimation_stages")); // tiles have no one list
}

TEST(PcdToRibbons, TiledRunLoadsAnAsciiPlyWholeAndTilesIt)
{
  const TempDir dir;
  const std::string ascii = dir.path("tiled_ascii.ply");
  const ToolRun r =
    tool(test_clouds::dataPath("bun_zipper.ply") + " --tile-size 0 --memory 0.01 -o " + ascii);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(pcl_ribbons::loadRibbonsPLY(ascii).graph.rows(),
            test_clouds::bunnyMesh().cloud->size());
}

TEST(PcdToRibbons, ATiledRunRemovesOutliersFromACloudLoadedWhole)
{
  // An ASCII cloud is loaded whole, then tiled: --remove-outliers takes out the one piece's rows
  // (one tile is the one piece's bytes), and many tiles write their picture and ribbons.
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply") + " --remove-outliers 1";
  const std::string one = dir.path("one.ply"), tile = dir.path("tile.ply");
  ASSERT_EQ(tool(input + " -o " + one).code, 0);
  const ToolRun r = tool(input + " --tile-size 10 -o " + tile);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(fileText(one) == fileText(tile));
  const std::string svg = dir.path("tiled.svg"), ply = dir.path("tiled.ply");
  const ToolRun many = tool(input + " --tile-size 0.05 --svg " + svg + " -o " + ply);
  ASSERT_EQ(many.code, 0) << many.err;
  EXPECT_TRUE(exists(svg));
  EXPECT_TRUE(exists(ply));
}

namespace {

/** bun_zipper's vertices as a binary PCD. */
void
writeBunnyPcd(const std::string& path)
{
  ASSERT_EQ(pcl::io::savePCDFileBinary(path, *test_clouds::bunnyMesh().cloud), 0) << path;
}

} // namespace

TEST(PcdToRibbons, TiledRunRefusesABinaryPcdCutShortAndLeavesNothing)
{
  // A clear error, exit 4, no output, no temporary left.
  const TempDir dir;
  const std::string full = dir.path("tiled_full.pcd"), cut = dir.path("tiled_cut.pcd");
  const std::string ply = dir.path("tiled_bad.ply");
  ASSERT_NO_FATAL_FAILURE(writeBunnyPcd(full));
  std::ifstream in(full, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::ofstream(cut, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  const ToolRun r = tool(cut + " --tile-size 0.05 -o " + ply + " --stats " + dir.path("cut.json"));
  EXPECT_EQ(r.code, 4) << r.err;
  EXPECT_NE(r.err.find("truncated"), std::string::npos) << r.err;
  EXPECT_FALSE(exists(ply));
}

TEST(PcdToRibbons, TiledRunRefusesTilesTooSmallToCount)
{
  const TempDir dir;
  const std::string full = dir.path("tiled_full.pcd"), ply = dir.path("tiled_bad.ply");
  ASSERT_NO_FATAL_FAILURE(writeBunnyPcd(full));
  const ToolRun t = tool(full + " --tile-size 1e-9 -o " + ply);
  EXPECT_EQ(t.code, 2) << t.err;
  EXPECT_NE(t.err.find("1e-09"), std::string::npos) << t.err;
  EXPECT_FALSE(exists(ply));
}

TEST(PcdToRibbons, ACloudWithoutAFinitePointIsRefusedWholeAndTiled)
{
  const TempDir dir;
  const std::string ply = dir.path("tiled_bad.ply");
  pcl::PointCloud<pcl::PointXYZ> none;
  none.push_back(pcl::PointXYZ(std::numeric_limits<float>::quiet_NaN(), 0.f, 0.f));
  none.push_back(pcl::PointXYZ(0.f, std::numeric_limits<float>::infinity(), 0.f));
  const std::string nan = dir.path("tiled_nan.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(nan, none), 0);
  for (const char* size : { "0", "0.05" }) {
    const ToolRun t = tool(nan + " --tile-size " + size + " -o " + ply);
    EXPECT_EQ(t.code, 7) << size << ": " << t.err;
    EXPECT_NE(t.err.find("holds 2 points but none with finite coordinates"), std::string::npos)
      << t.err;
  }
  EXPECT_FALSE(exists(ply));
}

TEST(PcdToRibbons, RibbonsInputDrawsAndMeasuresARibbonsFileAsItIs)
{
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const std::string ply = dir.path("again.ply"), first = dir.path("again1.json"),
                    second = dir.path("again2.json");
  const std::string svg = dir.path("again.svg"), copy = dir.path("again_copy.ply");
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
}

TEST(PcdToRibbons, RibbonsInputRefusesWhatNeedsTheInputCloud)
{
  const TempDir dir;
  const std::string ply = dir.path("again.ply");
  ASSERT_EQ(tool(test_clouds::dataPath("bun_zipper.ply") + " --seed 3 -o " + ply).code, 0);
  const ToolRun r = tool(ply + " --ribbons-input --frames " + dir.path("again.pcd"));
  EXPECT_EQ(r.code, 2) << r.err;
}

TEST(PcdToRibbons, RibbonsInputRefusesACloud)
{
  const TempDir dir;
  const ToolRun r = tool(test_clouds::dataPath("bun_zipper.ply") + " --ribbons-input --svg " +
                         dir.path("again2.svg"));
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

/** A survey's coordinates (UTM: hundreds of kilometres). */
const Eigen::Vector3d survey_offset(512345.678, 5123456.789, 123.4);
/** bun_zipper's first point plus survey_offset, rounded. */
const Eigen::Vector3d survey_origin(512346.0, 5123457.0, 123.0);

} // namespace

TEST(PcdToRibbons, DoublesFarFromTheOriginKeepTheirPrecision)
{
  // A survey's coordinates as doubles: as floats the bunny's points would be half a metre apart
  // at best, and no point had a frame. Read relative to an origin (the first point rounded), they
  // give the ribbons of the bunny at zero, whole and tiled, and every output says where they are.
  const TempDir dir;
  const Eigen::Vector3d& offset = survey_offset;
  const Eigen::Vector3d& origin = survey_origin;
  const std::string far = dir.path("far_doubles.ply"), near = dir.path("near_doubles.ply");
  ASSERT_NO_FATAL_FAILURE(writeDoublePly(far, offset));
  ASSERT_NO_FATAL_FAILURE(writeDoublePly(near, Eigen::Vector3d::Zero()));
  for (const bool tiled : { false, true }) {
    SCOPED_TRACE(tiled ? "tiled" : "whole");
    const std::string extra = tiled ? " --tile-size 0.05" : "";
    const std::string run = tiled ? "tiled_" : "whole_";
    const std::string far_ply = dir.path(run + "far_ribbons.ply"),
                      far_json = dir.path(run + "far.json");
    const std::string near_ply = dir.path(run + "near_ribbons.ply"),
                      near_json = dir.path(run + "near.json");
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
}

TEST(PcdToRibbons, RibbonsFarFromTheOriginKeepTheirOriginWhenWrittenAgain)
{
  // Read back as ribbons and written again, the origin stays.
  const TempDir dir;
  const std::string far = dir.path("far_doubles.ply");
  ASSERT_NO_FATAL_FAILURE(writeDoublePly(far, survey_offset));
  const std::string again = dir.path("far_again.ply");
  const std::string kept = dir.path("far_kept.ply");
  ASSERT_EQ(tool(far + " -o " + kept).code, 0);
  ASSERT_EQ(tool(kept + " --ribbons-input -o " + again).code, 0);
  EXPECT_EQ(pcl_ribbons::loadRibbonsPLY(again).origin, survey_origin);
}

TEST(PcdToRibbons, TheFramesOfDoublesFarFromTheOriginKeepTheInputsCoordinates)
{
  // The frames PCD keeps the input's x, y, z (doubles, not moved).
  const TempDir dir;
  const std::string far = dir.path("far_doubles.ply");
  ASSERT_NO_FATAL_FAILURE(writeDoublePly(far, survey_offset));
  const std::string frames = dir.path("far_frames.pcd");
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
  EXPECT_EQ(x0, bunny[0].x + survey_offset.x());
}

TEST(PcdToRibbons, RepeatedPointsAreCountedOnceWholeAndTiled)
{
  // bun_zipper's vertices, then each again in a shuffled order, then a third time: the ribbons
  // of the bunny given once, whole and tiled, every repeat with its first row's frame.
  const TempDir dir;
  pcl::PointCloud<pcl::PointXYZ> bunny;
  ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), bunny), 0);
  pcl::PointCloud<pcl::PointXYZ> repeated = bunny;
  std::vector<std::size_t> shuffled(bunny.size());
  for (std::size_t i = 0; i < shuffled.size(); ++i)
    shuffled[i] = (i * 7919) % bunny.size(); // 7919 is prime: a permutation
  for (const std::size_t i : shuffled)
    repeated.push_back(bunny[i]);
  repeated += bunny;
  const std::string once = dir.path("once.pcd"), thrice = dir.path("thrice.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(once, bunny), 0);
  ASSERT_EQ(pcl::io::savePCDFileBinary(thrice, repeated), 0);
  for (const bool tiled : { false, true }) {
    SCOPED_TRACE(tiled ? "tiled" : "whole");
    const std::string extra = tiled ? " --tile-size 0.05" : "";
    const std::string run = tiled ? "tiled_" : "whole_";
    const std::string a_ply = dir.path(run + "once_r.ply"), a_json = dir.path(run + "once.json");
    const std::string b_ply = dir.path(run + "thrice_r.ply"),
                      b_json = dir.path(run + "thrice.json");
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
  // (and not that the planes are scan lines), whole and tiled, and the stats give the ratio.
  const TempDir dir;
  pcl::PointCloud<pcl::PointXYZ> bunny;
  ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), bunny), 0);
  pcl::PointCloud<pcl::PointXYZ> rounded;
  for (const auto& p : bunny) {
    const Eigen::Vector3d q = 100.0 * p.getVector3fMap().cast<double>() + survey_offset;
    rounded.push_back(pcl::PointXYZ(
      static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z())));
  }
  const std::string floats = dir.path("far_floats.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(floats, rounded), 0);
  for (const std::string extra : { "", "--tile-size 5" }) {
    SCOPED_TRACE(extra);
    nlohmann::json j;
    const std::string said = toolReport(floats + " " + extra, j);
    EXPECT_GE(j["float_step_over_spacing"].get<double>(), pcl_ribbons::float_step_warning);
    EXPECT_NE(said.find("rounded to it when stored as float"), std::string::npos) << said;
    EXPECT_EQ(said.find("along one line"), std::string::npos) << said;
  }
}

TEST(PcdToRibbons, DoublesFarFromZeroAreNotSaidToBeRounded)
{
  // The same points as doubles are read relative to an origin and nothing is said.
  const TempDir dir;
  pcl::PointCloud<pcl::PointXYZ> bunny;
  ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), bunny), 0);
  const std::string doubles = dir.path("far_doubles_100.pcd");
  {
    pcl::PCLPointCloud2 c =
      test_clouds::doubleXyzCloud(static_cast<std::uint32_t>(bunny.size()), 1, [&](std::size_t i) {
        return Eigen::Vector3d(100.0 * bunny[i].getVector3fMap().cast<double>() + survey_offset);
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
  // and the stats say so.
  const TempDir dir;
  auto xyz = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), *xyz), 0);
  pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> ne(2);
  ne.setInputCloud(xyz);
  ne.setKSearch(12);
  pcl::PointCloud<pcl::Normal> normals;
  ne.compute(normals);
  pcl::PointCloud<pcl::PointNormal> with;
  pcl::concatenateFields(*xyz, normals, with);
  const std::string turned = dir.path("bunny_pcl_normals.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(turned, with), 0);
  nlohmann::json a;
  const std::string said_a = toolReport(turned, a);
  EXPECT_FALSE(a["input_normals"]["signs_used"].get<bool>());
  EXPECT_GT(a["input_normals"]["opposite_pairs"].get<double>(), 0.01);
  EXPECT_NE(said_a.find("their signs are not"), std::string::npos) << said_a;
}

TEST(PcdToRibbons, NormalsFacingOutwardsKeepTheirSigns)
{
  // chef.pcd's normals (outwards) keep their signs, and nothing is said.
  nlohmann::json b;
  const std::string said_b = toolReport(test_clouds::dataPath("chef.pcd"), b);
  EXPECT_TRUE(b["input_normals"]["signs_used"].get<bool>());
  EXPECT_EQ(said_b.find("their signs are not"), std::string::npos) << said_b;
}

namespace {

/**
 * The bunny scanned in lines 16 spacings apart, as a binary PCD: most frames come from one line
 * (their normals the range noise's).
 */
void
writeFarLines(const std::string& path)
{
  ASSERT_EQ(
    pcl::io::savePCDFileBinary(
      path,
      *quality_clouds::singleViewScan(test_clouds::dataPath("bun_zipper.ply"), 520, 1e-4f, 7, 16)),
    0);
}

} // namespace

TEST(PcdToRibbons, ScanLinesTooFarApartAreCountedAndTheToolSaysWhatToDo)
{
  const TempDir dir;
  const std::string cloud = dir.path("far_lines.pcd");
  ASSERT_NO_FATAL_FAILURE(writeFarLines(cloud));
  nlohmann::json whole;
  const std::string said = toolReport(cloud, whole);
  const auto linear = whole["linear_neighbourhoods"].get<std::size_t>();
  EXPECT_GT(static_cast<double>(linear),
            pcl_ribbons::linear_warning_share * whole["valid_points"].get<double>());
  EXPECT_NE(said.find("along one line only"), std::string::npos) << said;
  EXPECT_NE(said.find("--wide-k 64"), std::string::npos) << said;
}

TEST(PcdToRibbons, ScanLinesTooFarApartAreCountedAlikeInTiles)
{
  const TempDir dir;
  const std::string cloud = dir.path("far_lines.pcd");
  ASSERT_NO_FATAL_FAILURE(writeFarLines(cloud));
  nlohmann::json whole, tiled;
  toolReport(cloud, whole);
  toolReport(cloud + " --tile-size 0.05", tiled);
  EXPECT_EQ(tiled["linear_neighbourhoods"].get<std::size_t>(),
            whole["linear_neighbourhoods"].get<std::size_t>());
}

TEST(PcdToRibbons, ScanLinesTooFarApartMeetInTheWiderNeighbourhoodAndNothingIsSaid)
{
  // After the remedy (--wide-k 64) they are few and the tool says nothing.
  const TempDir dir;
  const std::string cloud = dir.path("far_lines.pcd");
  ASSERT_NO_FATAL_FAILURE(writeFarLines(cloud));
  nlohmann::json whole, wider;
  toolReport(cloud, whole);
  const std::string said_wider = toolReport(cloud + " --wide-k 64", wider);
  const auto linear = whole["linear_neighbourhoods"].get<std::size_t>();
  EXPECT_LT(wider["linear_neighbourhoods"].get<double>(), 0.1 * linear);
  EXPECT_EQ(said_wider.find("along one line"), std::string::npos) << said_wider;
}

TEST(RibbonsViewer, SaysTheScanLinesAreTooFarApartAsItStarts)
{
  const TempDir dir;
  const std::string cloud = dir.path("far_lines.pcd");
  ASSERT_NO_FATAL_FAILURE(writeFarLines(cloud));
  const ViewerRun v = viewer(cloud);
  ASSERT_EQ(v.status, 0) << v.cmd;
  EXPECT_NE(v.said.find("along one line only"), std::string::npos) << v.said;
}

namespace {

/**
 * 100k points at random on bun_zipper's faces and 1% as many at random in their box (dust,
 * flying pixels), the strays after the surface.
 */
constexpr std::size_t dust_surface = 100000;

void
writeDust(const std::string& path, std::size_t& size)
{
  const auto cloud = quality_clouds::withStrays(
    *quality_clouds::randomResampling(test_clouds::dataPath("bun_zipper.ply"), dust_surface), 0.01);
  size = cloud->size();
  ASSERT_EQ(pcl::io::savePCDFileBinary(path, *cloud), 0);
}

/** The tool on the dust cloud: its stats, what it said, and the rows without a frame. */
struct DustRun
{
  nlohmann::json stats;
  std::string report;
  std::size_t strays_out = 0, surface_out = 0; ///< rows without a frame among each
};

void
runOnDust(const TempDir& dir, bool keep, DustRun& run)
{
  const std::string input = dir.path("dust.pcd"), frames = dir.path("dust_frames.pcd");
  std::size_t size = 0;
  ASSERT_NO_FATAL_FAILURE(writeDust(input, size));
  run.report =
    toolReport(input + (keep ? " --keep-strays" : "") + " --frames " + frames, run.stats);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> out;
  ASSERT_EQ(pcl::io::loadPCDFile(frames, out), 0);
  ASSERT_EQ(out.size(), size);
  for (std::size_t i = 0; i < out.size(); ++i)
    (i < dust_surface ? run.surface_out : run.strays_out) += out[i].valid ? 0 : 1;
}

} // namespace

TEST(PcdToRibbons, StraysHaveNoFrameAndTheToolSaysHowMany)
{
  // The strays' ribbons drew wide black wedges across the picture. By default most strays have
  // no frame and no surface point loses its own; the tool says how many. Measured: 891 of the
  // 1,000 strays, no surface point.
  const TempDir dir;
  DustRun run;
  ASSERT_NO_FATAL_FAILURE(runOnDust(dir, false, run));
  EXPECT_EQ(run.stats["parameters"]["keep_strays"], false);
  EXPECT_EQ(run.stats["strays"].get<std::size_t>(), run.strays_out + run.surface_out);
  EXPECT_EQ(run.surface_out, 0u);
  EXPECT_GE(run.strays_out, dust_surface / 100 * 3 / 4);
  EXPECT_TRUE(run.report.find("strays") != std::string::npos) << run.report;
  EXPECT_NE(run.report.find("--keep-strays"), std::string::npos) << run.report;
}

TEST(PcdToRibbons, KeepStraysFramesEveryPoint)
{
  const TempDir dir;
  DustRun run;
  ASSERT_NO_FATAL_FAILURE(runOnDust(dir, true, run));
  EXPECT_EQ(run.stats["parameters"]["keep_strays"], true);
  EXPECT_EQ(run.stats["strays"].get<std::size_t>(), run.strays_out + run.surface_out);
  EXPECT_EQ(run.surface_out, 0u);
  EXPECT_EQ(run.strays_out, 0u);
  EXPECT_FALSE(run.report.find("strays") != std::string::npos) << run.report;
}

TEST(RibbonsViewer, SaysHowManyStraysUnlessKept)
{
  // The viewer says it too, as it starts, and --keep-strays works there as well.
  const TempDir dir;
  const std::string input = dir.path("dust.pcd");
  std::size_t size = 0;
  ASSERT_NO_FATAL_FAILURE(writeDust(input, size));
  for (const bool keep : { false, true }) {
    const ViewerRun v = viewer(input + (keep ? " --keep-strays" : ""));
    ASSERT_EQ(v.status, 0) << v.cmd;
    EXPECT_EQ(v.said.find("strays") != std::string::npos, !keep) << v.said;
  }
}

namespace {

/** Four scans of bun_zipper from around it, each but the first moved by `offset` spacings. */
void
writeViews(const std::string& path, float offset)
{
  const auto views =
    quality_clouds::misregisteredViews(test_clouds::dataPath("bun_zipper.ply"), 4, offset);
  ASSERT_EQ(pcl::io::savePCDFileBinary(path, *views), 0);
}

} // namespace

TEST(PcdToRibbons, MisregisteredScansAreSaid)
{
  // Overlapping scans left 3 spacings apart: the tool says so (and how far), whole and in tiles,
  // and the stats hold the share.
  const TempDir dir;
  const std::string input = dir.path("views.pcd");
  ASSERT_NO_FATAL_FAILURE(writeViews(input, 3.f));
  for (const bool tiled : { false, true }) {
    SCOPED_TRACE(tiled ? "tiled" : "whole");
    nlohmann::json j;
    const std::string report = toolReport(input + (tiled ? " --tile-size 0.05" : ""), j);
    EXPECT_GT(j["two_layers"]["share"].get<double>(), 0.06);
    EXPECT_TRUE(report.find("two surfaces") != std::string::npos) << report;
    EXPECT_NE(report.find("register"), std::string::npos) << report;
  }
}

TEST(PcdToRibbons, RegisteredScansAreSaidNothing)
{
  const TempDir dir;
  const std::string input = dir.path("views.pcd");
  ASSERT_NO_FATAL_FAILURE(writeViews(input, 0.f));
  nlohmann::json j;
  const std::string report = toolReport(input, j);
  EXPECT_LT(j["two_layers"]["share"].get<double>(), 0.005);
  EXPECT_FALSE(report.find("two surfaces") != std::string::npos) << report;
}

namespace {

/**
 * A scan whose depths come in steps of three spacings (quality_clouds::quantisedSingleViewScan),
 * as a binary PCD.
 */
void
writeSteppedScan(const std::string& path, quality_clouds::Cloud::Ptr& scan)
{
  scan = quality_clouds::quantisedSingleViewScan(test_clouds::dataPath("bun_zipper.ply"));
  ASSERT_EQ(pcl::io::savePCDFileBinary(path, *scan), 0) << path;
}

/** The tool on `args`: whether it said the depths come in steps; the rows mended, their share. */
bool
saysDepthSteps(const std::string& args, std::size_t& mended, double& share)
{
  nlohmann::json j;
  const std::string report = toolReport(args, j);
  mended = j["depth_steps"]["mended"].get<std::size_t>();
  share = j["depth_steps"]["share"].get<double>();
  return report.find("the depths come in steps") != std::string::npos;
}

} // namespace

TEST(PcdToRibbons, DepthStepsAreMendedAndSaid)
{
  const TempDir dir;
  const std::string input = dir.path("steps.pcd");
  quality_clouds::Cloud::Ptr scan;
  ASSERT_NO_FATAL_FAILURE(writeSteppedScan(input, scan));
  std::size_t whole = 0;
  double share = 0.0;
  EXPECT_TRUE(saysDepthSteps(input, whole, share));
  EXPECT_GT(whole, scan->size() / 2);
  EXPECT_GT(share, 0.5);
}

TEST(PcdToRibbons, DepthStepsAreMendedAlikeInTiles)
{
  const TempDir dir;
  const std::string input = dir.path("steps.pcd");
  quality_clouds::Cloud::Ptr scan;
  ASSERT_NO_FATAL_FAILURE(writeSteppedScan(input, scan));
  std::size_t whole = 0, tiled = 0;
  double share = 0.0, tiled_share = 0.0;
  saysDepthSteps(input, whole, share);
  EXPECT_TRUE(saysDepthSteps(input + " --tile-size 0.05", tiled, tiled_share));
  EXPECT_LT(std::abs(double(tiled) - double(whole)), 0.01 * double(whole));
  EXPECT_LT(std::abs(tiled_share - share), 0.03); // sampled over the cloud before the tiles
}

TEST(PcdToRibbons, KeepDepthStepsLeavesThemWholeAndInTiles)
{
  const TempDir dir;
  const std::string input = dir.path("steps.pcd");
  quality_clouds::Cloud::Ptr scan;
  ASSERT_NO_FATAL_FAILURE(writeSteppedScan(input, scan));
  std::size_t kept = 0;
  double kept_share = 0.0;
  EXPECT_FALSE(saysDepthSteps(input + " --keep-depth-steps", kept, kept_share));
  EXPECT_EQ(kept, 0u);
  EXPECT_FALSE(saysDepthSteps(input + " --keep-depth-steps --tile-size 0.05", kept, kept_share));
  EXPECT_EQ(kept, 0u);
}

TEST(PcdToRibbons, TheSensorsAxisForDepthStepsIsTheViewpointsOrientation)
{
  // The sensor's axis is the file's VIEWPOINT orientation, read by the whole load (binary), by the
  // tiles' file reader and from an ASCII file loaded whole.
  const TempDir dir;
  const std::string input = dir.path("steps.pcd");
  quality_clouds::Cloud::Ptr scan;
  ASSERT_NO_FATAL_FAILURE(writeSteppedScan(input, scan));
  std::size_t whole = 0, turned = 0;
  double share = 0.0, turned_share = 0.0;
  saysDepthSteps(input, whole, share);
  const Eigen::Quaternionf turn(
    Eigen::AngleAxisf(0.7f, Eigen::Vector3f(1.f, 2.f, 0.5f).normalized()));
  pcl::PointCloud<pcl::PointXYZ> seen;
  for (const auto& p : *scan) {
    const Eigen::Vector3f q = turn * p.getVector3fMap();
    seen.push_back(pcl::PointXYZ(q.x(), q.y(), q.z()));
  }
  seen.sensor_orientation_ = turn;
  const std::string binary = dir.path("steps_turned.pcd"),
                    ascii = dir.path("steps_turned_ascii.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(binary, seen), 0);
  ASSERT_EQ(pcl::io::savePCDFileASCII(ascii, seen), 0);
  for (const std::string& args :
       { binary, binary + " --tile-size 0.05", ascii + " --tile-size 0.05" }) {
    EXPECT_TRUE(saysDepthSteps(args, turned, turned_share)) << args;
    EXPECT_GT(turned, whole * 9 / 10) << args;
  }
}

TEST(PcdToRibbons, AScanWithoutDepthStepsIsSaidNothing)
{
  const TempDir dir;
  const std::string clean = dir.path("no_steps.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(
              clean, *quality_clouds::singleViewScan(test_clouds::dataPath("bun_zipper.ply"))),
            0);
  std::size_t kept = 0;
  double kept_share = 0.0;
  EXPECT_FALSE(saysDepthSteps(clean, kept, kept_share));
  EXPECT_EQ(kept, 0u);
  EXPECT_LT(kept_share, 0.01);
}

namespace {

/** bun_zipper's vertices and a tenth as many points at random in their box (flying pixels). */
void
verticesWithStrays(pcl::PointCloud<pcl::PointXYZ>& cloud, std::size_t& surface)
{
  pcl::PointCloud<pcl::PointXYZ> vertices;
  ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), vertices), 0);
  surface = vertices.size();
  cloud = *quality_clouds::withStrays(vertices, 0.1);
}

} // namespace

TEST(PcdToRibbons, RemoveOutliersTakesOutWhatPclsStatisticalFilterDoes)
{
  // --remove-outliers 1 takes out the points PCL's StatisticalOutlierRemoval (mean_k = k,
  // multiplier 1) does, nearly all of them strays; they get no frame, the rows stay.
  const TempDir dir;
  std::size_t surface = 0;
  pcl::PointCloud<pcl::PointXYZ> cloud;
  ASSERT_NO_FATAL_FAILURE(verticesWithStrays(cloud, surface));
  ASSERT_EQ(cloud.size(), surface + surface / 10);
  const std::string input = dir.path("strays.pcd"), frames = dir.path("strays_frames.pcd"),
                    stats = dir.path("strays.json");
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
  EXPECT_GE(strays_out, surface / 10 * 8 / 10);
  EXPECT_LE(surface_out, surface / 200);
  EXPECT_EQ(disagree, 0u); // the same rows as PCL's filter
}

TEST(PcdToRibbons, NoOutlierIsRemovedByDefault)
{
  // 0 (the default) keeps every point.
  const TempDir dir;
  std::size_t surface = 0;
  pcl::PointCloud<pcl::PointXYZ> cloud;
  ASSERT_NO_FATAL_FAILURE(verticesWithStrays(cloud, surface));
  const std::string input = dir.path("strays.pcd"), stats = dir.path("strays.json");
  ASSERT_EQ(pcl::io::savePCDFileBinary(input, cloud), 0);
  const std::string ribbons = dir.path("strays.ply");
  ASSERT_EQ(tool(input + " -o " + ribbons + " --stats " + stats).code, 0);
  nlohmann::json j;
  std::ifstream(stats) >> j;
  EXPECT_EQ(j["outliers_removed"], 0);
}

TEST(PcdToRibbons, RemoveOutliersIsRefusedForRibbonsMadeAlready)
{
  // Ribbons made already have no cloud to filter: refused with the reason, nothing written.
  const TempDir dir;
  std::size_t surface = 0;
  pcl::PointCloud<pcl::PointXYZ> cloud;
  ASSERT_NO_FATAL_FAILURE(verticesWithStrays(cloud, surface));
  const std::string input = dir.path("strays.pcd"), ribbons = dir.path("strays.ply");
  ASSERT_EQ(pcl::io::savePCDFileBinary(input, cloud), 0);
  ASSERT_EQ(tool(input + " -o " + ribbons).code, 0);
  const std::string again = dir.path("strays_again.ply");
  const ToolRun refused = tool(ribbons + " --ribbons-input --remove-outliers 1 -o " + again);
  EXPECT_EQ(refused.code, 2);
  EXPECT_NE(refused.err.find("--remove-outliers filters a cloud"), std::string::npos)
    << refused.err;
  EXPECT_FALSE(exists(again));
}
