// Hostile and unlucky inputs: a corpus of corrupted and extreme files, made at test time, run
// through both tools. Every case ends in success or a documented exit code with one line on
// stderr, never a signal; a failed run leaves every file that was there before byte-identical,
// and a symlink planted at a temporary name is never followed.
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <dirent.h>
#include <fstream>
#include <set>
#include <vector>
#include <sstream>

#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>

#include "temp_dir.h"
#include "test_clouds.h"
#include "tool_run.h"

namespace {

using namespace tool_run;

/** A small valid cloud: a bumpy 20 x 20 grid. */
pcl::PointCloud<pcl::PointXYZ>
smallCloud()
{
  pcl::PointCloud<pcl::PointXYZ> c;
  for (int j = 0; j < 20; ++j)
    for (int i = 0; i < 20; ++i)
      c.push_back(pcl::PointXYZ(0.1f * i, 0.17f * j, 0.01f * ((i * 7 + j * 3) % 5)));
  return c;
}

std::string
pcdBytes(const pcl::PointCloud<pcl::PointXYZ>& cloud, int mode) // 0 ascii, 1 binary, 2 compressed
{
  const TempDir scratch;
  const std::string p = scratch.path("cloud.pcd");
  pcl::PCDWriter w;
  if (mode == 0)
    w.writeASCII(p, cloud);
  else if (mode == 1)
    w.writeBinary(p, cloud);
  else
    w.writeBinaryCompressed(p, cloud);
  return read(p);
}

/** Replaces the header line starting with `key` by `line`. */
std::string
withLine(std::string bytes, const std::string& key, const std::string& line)
{
  const std::size_t at = bytes.find("\n" + key + " ");
  if (at == std::string::npos)
    return bytes;
  const std::size_t end = bytes.find('\n', at + 1);
  return bytes.replace(at + 1, end - at - 1, line);
}

const std::set<int> documented = { 0, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 13 };

/**
 * A case must end in success or a documented code (not 12), with one line when it fails; its
 * outputs go to the test's directory.
 */
void
expectClean(const TempDir& dir,
            const std::string& tool,
            const std::string& args,
            const std::string& what)
{
  const std::string out = dir.path("out.ply"), stats = dir.path("out.json");
  std::remove(out.c_str());
  std::remove(stats.c_str());
  const ToolRun r = runCommand(tool + " " + args + " -q -o " + out + " --stats " + stats);
  EXPECT_GE(r.code, 0) << what << ": killed by signal " << -r.code << "\n" << r.err;
  EXPECT_TRUE(documented.count(r.code)) << what << ": exit " << r.code << "\n" << r.err;
  if (r.code != 0) {
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << what << ": " << r.err;
    EXPECT_FALSE(exists(out)) << what;
    EXPECT_FALSE(exists(stats)) << what;
  }
  EXPECT_TRUE(temporaries(dir).empty()) << what << ": a temporary was left behind";
}

/** The cases of the corpus: name, file contents. */
std::vector<std::pair<std::string, std::string>>
makeCorpus()
{
  std::vector<std::pair<std::string, std::string>> c;
  const auto cloud = smallCloud();
  const char* modes[] = { "ascii", "binary", "compressed" };
  for (int m = 0; m < 3; ++m) {
    const std::string good = pcdBytes(cloud, m);
    const std::string tag = std::string(modes[m]) + "_";
    c.emplace_back(tag + "good.pcd", good);
    c.emplace_back(tag + "size_negative.pcd", withLine(good, "SIZE", "SIZE -4 4 4"));
    c.emplace_back(tag + "count_negative.pcd", withLine(good, "COUNT", "COUNT -1 1 1"));
    c.emplace_back(tag + "size_8.pcd", withLine(good, "SIZE", "SIZE 8 4 4"));
    c.emplace_back(tag + "count_2.pcd", withLine(good, "COUNT", "COUNT 2 1 1"));
    c.emplace_back(tag + "count_huge.pcd", withLine(good, "COUNT", "COUNT 1000000 1 1"));
    c.emplace_back(tag + "type_int.pcd", withLine(good, "TYPE", "TYPE I F F"));
    c.emplace_back(tag + "type_junk.pcd", withLine(good, "TYPE", "TYPE Q F F"));
    c.emplace_back(tag + "fields_short.pcd", withLine(good, "FIELDS", "FIELDS x y"));
    c.emplace_back(tag + "no_z.pcd", withLine(good, "FIELDS", "FIELDS x y w"));
    c.emplace_back(tag + "points_mismatch.pcd", withLine(good, "POINTS", "POINTS 401"));
    std::string no_points = good;
    no_points.erase(no_points.find("\nPOINTS ") + 1, no_points.find("\nDATA") - no_points.find("\nPOINTS "));
    c.emplace_back(tag + "no_points_line.pcd", no_points);
    c.emplace_back(tag + "z_twice.pcd", withLine(good, "FIELDS", "FIELDS x z z"));
    c.emplace_back(
      tag + "width_huge.pcd",
      withLine(withLine(good, "WIDTH", "WIDTH 400000000"), "POINTS", "POINTS 400000000"));
    c.emplace_back(tag + "width_overflow.pcd",
                   withLine(good, "WIDTH", "WIDTH 99999999999999999999999"));
    c.emplace_back(tag + "height_zero.pcd", withLine(good, "HEIGHT", "HEIGHT 0"));
    c.emplace_back(tag + "empty.pcd",
                   withLine(withLine(good, "WIDTH", "WIDTH 0"), "POINTS", "POINTS 0"));
    c.emplace_back(tag + "viewpoint_nan.pcd",
                   withLine(good, "VIEWPOINT", "VIEWPOINT nan 0 0 1 0 0 0"));
    c.emplace_back(tag + "data_junk.pcd", withLine(good, "DATA", "DATA zip"));
    for (const double f : { 0.1, 0.5, 0.9, 0.99 })
      c.emplace_back(tag + "cut_" + std::to_string(int(f * 100)) + ".pcd",
                     good.substr(0, static_cast<std::size_t>(good.size() * f)));
    // Bit flips, spread over the file (deterministic).
    for (int k = 0; k < 12; ++k) {
      std::string b = good;
      const std::size_t at = (k * 7919u + 13u) % b.size();
      b[at] = static_cast<char>(b[at] ^ (1 << (k % 8)));
      c.emplace_back(tag + "flip_" + std::to_string(k) + ".pcd", b);
    }
    if (m == 2) {
      // The two size words after the header.
      const std::size_t data = good.find("DATA binary_compressed\n") + 23;
      std::string zero = good, small = good, large = good;
      std::memset(&zero[data], 0, 8);
      const std::uint32_t n = 4800, z = 0, big = 0x7fffffff;
      std::memcpy(&small[data], &n, 4);
      std::memcpy(&small[data + 4], &z, 4);
      std::memcpy(&large[data], &big, 4);
      c.emplace_back(tag + "words_zero.pcd", zero);
      c.emplace_back(tag + "words_n_0.pcd", small);
      c.emplace_back(tag + "words_huge.pcd", large);
    }
  }
  // Coordinates: NaN, Inf, huge, double, degenerate.
  {
    auto make = [&](float v, const char* name) {
      auto cl = cloud;
      cl[7].x = v;
      c.emplace_back(name, pcdBytes(cl, 1));
    };
    make(std::numeric_limits<float>::quiet_NaN(), "coord_nan.pcd");
    make(std::numeric_limits<float>::infinity(), "coord_inf.pcd");
    make(1e30f, "coord_1e30.pcd");
    make(3e38f, "coord_3e38.pcd");
    auto all = cloud;
    for (auto& p : all)
      p.x = p.y = p.z = 1e20f;
    c.emplace_back("coord_all_1e20.pcd", pcdBytes(all, 1));
    auto same = cloud;
    for (auto& p : same)
      p.x = p.y = p.z = 1.f;
    c.emplace_back("identical.pcd", pcdBytes(same, 0));
    auto line = cloud;
    for (std::size_t i = 0; i < line.size(); ++i)
      line[i] = pcl::PointXYZ(0.01f * i, 0.f, 0.f);
    c.emplace_back("collinear.pcd", pcdBytes(line, 0));
    c.emplace_back("one_point.pcd",
                   "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\n"
                   "HEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n");
    std::ostringstream dbl;
    dbl << "VERSION .7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 400\nHEIGHT 1\n"
           "POINTS 400\nDATA ascii\n";
    for (const auto& p : cloud)
      dbl << p.x << ' ' << p.y << ' ' << p.z << '\n';
    c.emplace_back("double_xyz.pcd", dbl.str());
    std::string i16 =
      withLine(withLine(pcdBytes(cloud, 0), "SIZE", "SIZE 2 2 2"), "TYPE", "TYPE I I I");
    c.emplace_back("int16_xyz.pcd", i16);
  }
  // PLY.
  {
    std::ostringstream ply;
    ply << "ply\nformat ascii 1.0\nelement vertex 400\nproperty float x\nproperty float y\n"
           "property float z\nend_header\n";
    for (const auto& p : cloud)
      ply << p.x << ' ' << p.y << ' ' << p.z << '\n';
    const std::string good = ply.str();
    c.emplace_back("ply_good.ply", good);
    std::string huge = good;
    huge.replace(huge.find("400"), 3, "99999999999999");
    c.emplace_back("ply_vertex_huge.ply", huge);
    std::string neg = good;
    neg.replace(neg.find("400"), 3, "-5");
    c.emplace_back("ply_vertex_negative.ply", neg);
    c.emplace_back("ply_cut.ply", good.substr(0, good.size() / 3));
    c.emplace_back("ply_no_end.ply", good.substr(0, 60));
    std::string noz = good;
    noz.replace(noz.find("property float z"), 16, "property float w");
    c.emplace_back("ply_no_z.ply", noz);
    std::string intx = good;
    intx.replace(intx.find("property float x"), 16, "property short x");
    c.emplace_back("ply_short_x.ply", intx);
    std::string x_twice = good;
    x_twice.replace(x_twice.find("property float y"), 16, "property float x");
    c.emplace_back("ply_x_twice.ply", x_twice);
    c.emplace_back("ply_list_float.ply",
                   "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                   "property float z\nelement face 1\nproperty list float int vertex_indices\n"
                   "end_header\n0 0 0\n3 0 0 0\n");
    const TempDir scratch;
    const std::string bin_path = scratch.path("cloud.ply");
    pcl::io::savePLYFileBinary(bin_path, cloud);
    const std::string bin = read(bin_path);
    c.emplace_back("ply_binary_good.ply", bin);
    c.emplace_back("ply_binary_cut.ply", bin.substr(0, bin.size() - 100));
    std::string binhuge = bin;
    const auto v = binhuge.find("element vertex ");
    binhuge.replace(v + 15, binhuge.find('\n', v) - v - 15, "4000000000");
    c.emplace_back("ply_binary_vertex_huge.ply", binhuge);
    for (int k = 0; k < 8; ++k) {
      std::string b = bin;
      const std::size_t at = (k * 104729u + 7u) % b.size();
      b[at] = static_cast<char>(b[at] ^ (1 << (k % 8)));
      c.emplace_back("ply_flip_" + std::to_string(k) + ".ply", b);
    }
  }
  return c;
}

/** The corpus, made once per test process. */
const std::vector<std::pair<std::string, std::string>>&
corpus()
{
  static const auto c = makeCorpus();
  return c;
}

/** The bytes of the corpus's case `name` ("" if there is none). */
std::string
corpusBytes(const std::string& name)
{
  for (const auto& [n, b] : corpus())
    if (n == name)
      return b;
  return std::string();
}

/** pcd_to_ribbons on the corpus's case `name`, written to the test's directory, nothing out. */
ToolRun
runOnCorpusFile(const TempDir& dir, const std::string& name)
{
  std::string path;
  for (const auto& [n, b] : corpus())
    if (n == name)
      path = write(dir, n, b);
  return runCommand(std::string(PCD_TO_RIBBONS) + " " + path + " -q");
}

} // namespace

TEST(HostileInputs, EveryCorruptFileIsRefusedCleanlyOrWorks)
{
  const TempDir dir;
  int refused = 0, worked = 0;
  for (const auto& [name, bytes] : corpus()) {
    const std::string path = write(dir, name, bytes);
    expectClean(dir, PCD_TO_RIBBONS, path, name);
    const ToolRun r = runCommand(std::string(PCD_TO_RIBBONS) + " " + path + " -q");
    (r.code == 0 ? worked : refused) += 1;
    std::remove(path.c_str());
  }
  EXPECT_GT(refused, 40);
  EXPECT_GT(worked, 5);
}

TEST(HostileInputs, WhatMustWorkWorks)
{
  const TempDir dir;
  for (const char* ok : { "ascii_good.pcd",
                          "binary_good.pcd",
                          "compressed_good.pcd",
                          "double_xyz.pcd",
                          "ply_good.ply",
                          "ply_binary_good.ply",
                          "coord_nan.pcd" })
    EXPECT_EQ(runOnCorpusFile(dir, ok).code, 0) << ok << ": " << runOnCorpusFile(dir, ok).err;
}

TEST(HostileInputs, WhatMustNotWorkIsRefusedWithItsReason)
{
  const TempDir dir;
  const std::pair<const char*, const char*> refusals[] = {
    { "compressed_size_negative.pcd", "SIZE \"-4\"" },
    { "ascii_count_negative.pcd", "COUNT \"-1\"" },
    { "compressed_size_8.pcd", "uncompressed size" },
    { "compressed_width_huge.pcd", "uncompressed size" },
    { "binary_count_huge.pcd", "x, y and z must be single floats" },
    { "int16_xyz.pcd", "unsupported type I2" },
    { "compressed_words_zero.pcd", "compressed size (0 bytes)" },
    { "compressed_words_n_0.pcd", "compressed size (4800 bytes) does not fit" },
    { "binary_cut_50.pcd", "truncated" },
    { "ply_vertex_huge.ply", "cannot hold them" },
    { "ply_binary_vertex_huge.ply", "cannot hold them" },
    { "ply_short_x.ply", "unsupported type short" },
    { "coord_1e30.pcd", "beyond 1e18" },
    { "coord_3e38.pcd", "beyond 1e18" },
    { "binary_no_points_line.pcd", "has no POINTS line" },
    { "compressed_z_twice.pcd", "names the field z twice" },
    { "ply_x_twice.ply", "have the property x twice" },
  };
  for (const auto& [name, words] : refusals) {
    const ToolRun r = runOnCorpusFile(dir, name);
    EXPECT_EQ(r.code, 4) << name << ": " << r.err;
    EXPECT_NE(r.err.find(words), std::string::npos) << name << ": " << r.err;
  }
}

TEST(HostileInputs, DegenerateAndEmptyCloudsEndWithTheirOwnCodes)
{
  const TempDir dir;
  EXPECT_EQ(runOnCorpusFile(dir, "identical.pcd").code, 7);
  EXPECT_EQ(runOnCorpusFile(dir, "ascii_height_zero.pcd").code, 4);
  EXPECT_EQ(runOnCorpusFile(dir, "ascii_empty.pcd").code, 6);
  EXPECT_EQ(runOnCorpusFile(dir, "binary_empty.pcd").code, 6);
}

namespace {

/**
 * 20,000 points, so that a radius of 1e9 would give every point 20,000 neighbours, written to the
 * test's directory: the path.
 */
std::string
writeOptionsCloud(const TempDir& dir)
{
  pcl::PointCloud<pcl::PointXYZ> cloud;
  for (int i = 0; i < 20000; ++i)
    cloud.push_back(pcl::PointXYZ(0.01f * (i % 200), 0.01f * (i / 200), 0.001f * (i % 7)));
  return write(dir, "options.pcd", pcdBytes(cloud, 1));
}

} // namespace

TEST(HostileInputs, OptionExtremesAreRefused)
{
  const TempDir dir;
  const std::string input = writeOptionsCloud(dir);
  const std::pair<const char*, int> cases[] = {
    { "-k 100000", 8 },
    { "-k -3", 8 },
    { "--radius 1e9", 8 },
    { "--radius nan", 8 },
    { "--radius inf", 8 },
    { "--azimuth nan", 2 },
    { "--distance inf", 2 },
    { "--elevation 1e40", 2 },
    { "--size 99999x1", 2 },
    { "--threads 99999", 2 },
    { "--lod -1", 2 },
    { "--seed -1", 2 },
    { "--wmax inf", 9 },
    { "--tau nan", 9 },
    { "--viewpoint nan,0,0", 2 },
  };
  for (const auto& [args, code] : cases) {
    const ToolRun r = runCommand(std::string(PCD_TO_RIBBONS) + " " + input + " " + args);
    EXPECT_EQ(r.code, code) << args << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << ": " << r.err;
  }
}

TEST(HostileInputs, TheViewerRefusesAWindowTooLarge)
{
  const TempDir dir;
  const std::string input = writeOptionsCloud(dir);
  const ToolRun big =
    runCommand(std::string(RIBBONS_VIEWER) + " " + input + " --size 16384x16384 --exit");
  EXPECT_EQ(big.code, 2) << big.err;
}

TEST(HostileInputs, TheViewerRefusesTheFilesTheToolRefuses)
{
  const TempDir dir;
  for (const char* name : { "compressed_words_n_0.pcd", "ply_vertex_huge.ply", "coord_3e38.pcd" }) {
    const std::string path = write(dir, name, corpusBytes(name));
    const ToolRun r = runCommand(std::string(RIBBONS_VIEWER) + " " + path + " --exit");
    EXPECT_EQ(r.code, 4) << name << ": " << r.err;
  }
}

TEST(HostileInputs, TheViewerEndsEveryCorruptFileCleanlyOrShowsIt)
{
  // The whole corpus through the viewer: the same promise (a window for one frame where the
  // file is good).
  const TempDir dir;
  for (const auto& [name, bytes] : corpus()) {
    const std::string path = write(dir, name, bytes);
    const ToolRun r = runCommand(std::string(RIBBONS_VIEWER) + " " + path + " --exit");
    EXPECT_GE(r.code, 0) << name << ": killed by signal " << -r.code << "\n" << r.err;
    EXPECT_TRUE(documented.count(r.code)) << name << ": exit " << r.code << "\n" << r.err;
    if (r.code != 0) {
      EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << name << ": " << r.err;
    }
    std::remove(path.c_str());
  }
}

TEST(NeverLoseAFile, AnOutputThatIsTheInputIsRefused)
{
  const TempDir dir;
  const std::string input = write(dir, "self.ply", read(test_clouds::dataPath("bun_zipper.ply")));
  const std::string before = read(input);
  const ToolRun r = runCommand(std::string(PCD_TO_RIBBONS) + " " + input + " -o " + input);
  EXPECT_EQ(r.code, 10) << r.err;
  EXPECT_NE(r.err.find("is the input"), std::string::npos) << r.err;
  EXPECT_EQ(read(input), before);
}

TEST(NeverLoseAFile, AnOutputThatIsALinkToTheInputIsRefused)
{
  const TempDir dir;
  const std::string input = write(dir, "self.ply", read(test_clouds::dataPath("bun_zipper.ply")));
  const std::string before = read(input);
  const std::string link = dir.path("link.ply");
  ASSERT_EQ(::symlink(input.c_str(), link.c_str()), 0);
  const ToolRun r = runCommand(std::string(PCD_TO_RIBBONS) + " " + input + " -o " + link);
  EXPECT_EQ(r.code, 10) << r.err;
  EXPECT_EQ(read(input), before);
}

TEST(NeverLoseAFile, FramesThatAreTheInputAreRefused)
{
  const TempDir dir;
  const std::string pcd = write(dir, "self.pcd", pcdBytes(smallCloud(), 1));
  const std::string pcd_before = read(pcd);
  const ToolRun r = runCommand(std::string(PCD_TO_RIBBONS) + " " + pcd + " --frames " + pcd);
  EXPECT_EQ(r.code, 10) << r.err;
  EXPECT_EQ(read(pcd), pcd_before);
}

namespace {

/** Older outputs in the test's directory, each holding a sentence. */
struct OlderFiles
{
  std::string ply, stats, frames;

  explicit OlderFiles(const TempDir& dir)
    : ply(write(dir, "old.ply", "old ribbons"))
    , stats(write(dir, "old.json", "old stats"))
    , frames(write(dir, "old.pcd", "old frames"))
  {
  }
};

/** Files may be at most 64 KiB; SIGXFSZ is ignored so that a write fails instead of killing. */
const std::string full_disk = "trap '' XFSZ; ulimit -f 128; ";

} // namespace

TEST(NeverLoseAFile, AFailedRunLeavesEveryOlderFileAsItWas)
{
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const OlderFiles old(dir);
  // The ribbons PLY (about 2.7 MB) fails after the stats would have been written.
  const ToolRun r = runCommand(full_disk + std::string(PCD_TO_RIBBONS) + " " + input + " -q -o " +
                               old.ply + " --frames " + old.frames + " --stats " + old.stats);
  EXPECT_EQ(r.code, 10) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  // The file is named as given, not by the temporary it was being written to.
  EXPECT_NE(r.err.find("cannot write " + old.ply + ":"), std::string::npos) << r.err;
  EXPECT_EQ(read(old.ply), "old ribbons");
  EXPECT_EQ(read(old.stats), "old stats");
  EXPECT_EQ(read(old.frames), "old frames");
  EXPECT_TRUE(temporaries(dir).empty());
}

TEST(NeverLoseAFile, FramesAloneOnAFullDiskLeaveTheOlderFramesAsTheyWere)
{
  // Written through a stream, so no SIGBUS.
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const OlderFiles old(dir);
  const ToolRun f = runCommand(full_disk + std::string(PCD_TO_RIBBONS) + " " + input +
                               " -q --frames " + old.frames);
  EXPECT_EQ(f.code, 10) << f.err;
  EXPECT_EQ(read(old.frames), "old frames");
  EXPECT_TRUE(temporaries(dir).empty());
}

TEST(NeverLoseAFile, ARunThatSucceedsReplacesEveryOlderFile)
{
  const TempDir dir;
  const std::string input = test_clouds::dataPath("bun_zipper.ply");
  const OlderFiles old(dir);
  const ToolRun ok = runCommand(std::string(PCD_TO_RIBBONS) + " " + input + " -q -o " + old.ply +
                                " --frames " + old.frames + " --stats " + old.stats);
  EXPECT_EQ(ok.code, 0) << ok.err;
  EXPECT_NE(read(old.ply), "old ribbons");
  EXPECT_NE(read(old.stats), "old stats");
  EXPECT_NE(read(old.frames), "old frames");
  EXPECT_TRUE(temporaries(dir).empty());
}

TEST(NeverLoseAFile, ARunStoppedByASignalLeavesNoTemporary)
{
  // Ctrl-C (SIGINT) or a kill (SIGTERM) while a run writes its outputs: the tool's handler
  // unlinks its temporaries and the library writers' before it ends as the signal ends it, so no
  // hidden half-written file is left beside the outputs; an output present is whole.
  const TempDir dir;
  pcl::PointCloud<pcl::PointXYZ> bunny, cloud;
  ASSERT_EQ(pcl::io::loadPLYFile(test_clouds::dataPath("bun_zipper.ply"), bunny), 0);
  for (int copy = 0; copy < 12; ++copy) // about 420k points
    for (const auto& p : bunny)
      cloud.push_back(pcl::PointXYZ(p.x + 1e-4f * copy, p.y - 7e-5f * copy, p.z + 3e-5f * copy));
  const std::string input = dir.path("stopped_input.pcd"), out = dir.path("stopped");
  ASSERT_EQ(pcl::io::savePCDFileBinary(input, cloud), 0);
  const std::string run = std::string(PCD_TO_RIBBONS) + " " + input + " -q -o " + out +
                          ".ply --frames " + out + ".pcd --svg " + out + ".svg --stats " + out +
                          ".json";
  const auto removeOutputs = [&] {
    for (const char* ext : { ".ply", ".pcd", ".svg", ".json" })
      ::unlink((out + ext).c_str());
  };
  // A whole run first, to aim the signals at its writing (the last part of its time).
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(runCommand(run).code, 0);
  const double elapsed =
    std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::ifstream stats(out + ".json");
  const std::string text((std::istreambuf_iterator<char>(stats)), std::istreambuf_iterator<char>());
  const auto field = [&](const std::string& name) {
    const auto at = text.find("\"" + name + "\":");
    return at == std::string::npos ? 0.0 : std::atof(text.c_str() + at + name.size() + 3);
  };
  const double writing = field("writing") + field("statistics") + field("other");
  ASSERT_GT(writing, 0.0) << text;
  removeOutputs();
  int stopped = 0;
  // Aimed at the writing, and, as a busy machine may run the first run slower than the others,
  // at a third of the run (which stops it in the estimation, where nothing is written yet).
  const std::vector<double> delays = { std::max(0.01, elapsed - 0.8 * writing),
                                       std::max(0.01, elapsed - 0.5 * writing),
                                       std::max(0.01, elapsed - 0.2 * writing),
                                       std::max(0.01, elapsed / 3.0) };
  for (const char* signal : { "INT", "TERM" })
    for (const double delay : delays) {
      const ToolRun r =
        runCommand("timeout -s " + std::string(signal) + " " + std::to_string(delay) + " " + run);
      stopped += r.code == 124; // timeout's code: the signal was sent
      EXPECT_TRUE(r.code == 0 || r.code == 124) << signal << " after " << delay << " s: " << r.err;
      const std::set<std::string> left = temporaries(dir);
      EXPECT_TRUE(left.empty()) << signal << " after " << delay << " s left " << *left.begin();
      removeOutputs();
    }
  EXPECT_GT(stopped, 0); // some runs were stopped, not all finished first
}

TEST(NeverLoseAFile, PlantedLinksAtTemporaryNamesAreNeverFollowed)
{
  const TempDir dir;
  const std::string victim = write(dir, "victim.txt", "precious");
  const std::string out = dir.path("planted.ply"), frames = dir.path("planted.pcd"),
                    stats = dir.path("planted.json");
  // The names the tool used to use, and the pattern of the new ones.
  for (const std::string& target : { out, frames, stats })
    for (const std::string& name :
         { target + ".tmp-pcd_to_ribbons", target + ".tmp1", target + ".tmp" }) {
      ASSERT_EQ(::symlink(victim.c_str(), name.c_str()), 0);
    }
  const ToolRun r = runCommand(std::string(PCD_TO_RIBBONS) + " " +
                               write(dir, "plant.pcd", pcdBytes(smallCloud(), 0)) + " -q -o " +
                               out + " --frames " + frames + " --stats " + stats);
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(read(victim), "precious");
  struct stat st;
  ASSERT_EQ(::lstat(out.c_str(), &st), 0);
  EXPECT_TRUE(S_ISREG(st.st_mode));
}

TEST(NeverLoseAFile, RunningOutOfMemoryIsItsOwnExitCode)
{
#ifdef PCL_RIBBONS_SANITIZED
  GTEST_SKIP() << "AddressSanitizer reserves terabytes of address space: ulimit -v cannot apply";
#endif
  // 200,000 points with k = 1000 need about 1.7 GB of neighbour slots; the process may use 1 GB.
  const TempDir dir;
  pcl::PointCloud<pcl::PointXYZ> big;
  for (int i = 0; i < 200000; ++i)
    big.push_back(pcl::PointXYZ(0.001f * (i % 500), 0.001f * (i / 500), 0.f));
  const std::string path = dir.path("big.pcd");
  pcl::io::savePCDFileBinary(path, big);
  const ToolRun r =
    runCommand("ulimit -v 1000000; " + std::string(PCD_TO_RIBBONS) + " " + path + " -k 1000 -q");
  EXPECT_EQ(r.code, 13) << r.err;
  EXPECT_NE(r.err.find("not enough memory for 200000 points"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

TEST(HostileInputs, TilesGiveEveryCorruptFileTheOnePiecesVerdict)
{
  // One reader: through --tile-size 0 (tiles chosen for the cloud) every case of the corpus ends
  // as it does in one piece, with the same exit code and, when refused, the same sentence.
  const TempDir dir;
  for (const auto& [name, bytes] : corpus()) {
    const std::string path = write(dir, name, bytes);
    const ToolRun whole = runCommand(std::string(PCD_TO_RIBBONS) + " " + path + " -q");
    const ToolRun tiled =
      runCommand(std::string(PCD_TO_RIBBONS) + " " + path + " -q --tile-size 0");
    EXPECT_EQ(tiled.code, whole.code) << name << "\none piece: " << whole.err
                                      << "tiles: " << tiled.err;
    if (whole.code != 0 && whole.code == tiled.code) {
      EXPECT_EQ(tiled.err, whole.err) << name;
    }
    EXPECT_TRUE(temporaries(dir).empty()) << name;
    std::remove(path.c_str());
  }
}
