// Hostile input, second round (issue #38): pictures that cannot be written, output names at the
// file system's longest, terminal escapes in a header, FIFOs as input and output, and messages
// about tiny numbers. Each case runs through pcd_to_ribbons, its tiled run (--tile-size 0) and
// ribbons_viewer where they apply, in the test's own directory.
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>

#include "temp_dir.h"
#include "tool_run.h"

namespace {

using namespace tool_run;

const std::string tool = PCD_TO_RIBBONS;
const std::string viewer = RIBBONS_VIEWER;

/** A small valid cloud, a bumpy 20 x 20 grid, as a binary PCD in the test's directory. */
std::string
gridCloud(const TempDir& dir, const std::string& name = "grid.pcd")
{
  pcl::PointCloud<pcl::PointXYZ> c;
  for (int j = 0; j < 20; ++j)
    for (int i = 0; i < 20; ++i)
      c.push_back(pcl::PointXYZ(0.1f * i, 0.17f * j, 0.01f * ((i * 7 + j * 3) % 5)));
  const std::string p = dir.path(name);
  pcl::io::savePCDFileBinary(p, c);
  return p;
}

int
lines(const std::string& s)
{
  return static_cast<int>(std::count(s.begin(), s.end(), '\n'));
}

/** Writes beyond 1 KB fail with EFBIG (SIGXFSZ ignored) in the command after this. */
const std::string tiny_file_limit = "trap '' XFSZ; ulimit -f 1; ";

} // namespace

TEST(HostileRoundTwo, APictureThatCannotBeWrittenIsAFileErrorNamingTheFile)
{
  const TempDir dir;
  const std::string input = gridCloud(dir);
  for (const std::string& cmd :
       { tiny_file_limit + tool + " " + input + " -q --png " + dir.path("p.png"),
         tiny_file_limit + viewer + " " + input + " --screenshot " + dir.path("p.png") +
           " --exit" }) {
    const ToolRun r = runCommand(cmd);
    EXPECT_EQ(r.code, 10) << cmd << "\n" << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("cannot write " + dir.path("p.png") + ":"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find(".p.png"), std::string::npos) << "names a temporary: " << r.err;
    EXPECT_FALSE(exists(dir.path("p.png")));
    EXPECT_TRUE(temporaries(dir).empty());
  }
}

TEST(HostileRoundTwo, AnOutputNameAsLongAsTheFileSystemAllowsIsWritten)
{
  const TempDir dir;
  const std::string input = gridCloud(dir);
  const long most = ::pathconf(dir.dir().c_str(), _PC_NAME_MAX);
  ASSERT_GT(most, 16);
  const std::string stem(static_cast<std::size_t>(most) - 4, 'n'); // + ".ply": the longest name
  const std::string ply = dir.path(stem + ".ply"), json = dir.path(stem.substr(1) + ".json");
  for (const std::string& extra : { std::string(), std::string(" --tile-size 0") }) {
    const ToolRun r = runCommand(tool + " " + input + " -q -o " + ply + " --stats " + json + extra);
    EXPECT_EQ(r.code, 0) << extra << "\n" << r.err;
    EXPECT_TRUE(exists(ply)) << extra;
    EXPECT_TRUE(exists(json)) << extra;
    EXPECT_TRUE(temporaries(dir).empty()) << extra;
    ::unlink(ply.c_str());
    ::unlink(json.c_str());
  }
  const std::string png = dir.path(stem + ".png");
  const ToolRun r = runCommand(tool + " " + input + " -q --png " + png);
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(exists(png));
  const ToolRun v = runCommand(viewer + " " + input + " --screenshot " + png + " --exit");
  EXPECT_EQ(v.code, 0) << v.err;
  EXPECT_TRUE(temporaries(dir).empty());
}

TEST(HostileRoundTwo, TerminalEscapesFromAHeaderAreShownEscaped)
{
  const TempDir dir;
  // A window title, a screen clear, a C1 control (CSI as UTF-8) and a byte that is not UTF-8.
  std::string bytes = read(gridCloud(dir));
  const std::string hostile = "\x1b]0;pwned\x07\x1b[2J\xc2\x9b\xff";
  const std::size_t at = bytes.find("TYPE F F F");
  ASSERT_NE(at, std::string::npos);
  bytes.replace(at, 10, "TYPE F F " + hostile);
  const std::string input = write(dir, "escapes.pcd", bytes);
  for (const std::string& cmd : { tool + " " + input + " -q",
                                  tool + " " + input + " -q --tile-size 0 -o " + dir.path("t.ply"),
                                  viewer + " " + input + " --exit" }) {
    const ToolRun r = runCommand(cmd);
    EXPECT_EQ(r.code, 4) << cmd << "\n" << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
    for (const char c : r.err)
      EXPECT_TRUE(c == '\n' ||
                  (static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) < 0x7f))
        << cmd << ": a raw byte " << int(static_cast<unsigned char>(c));
    EXPECT_NE(r.err.find("\\x1b]0;pwned\\x07\\x1b[2J\\xc2\\x9b\\xff"), std::string::npos) << r.err;
  }
  EXPECT_TRUE(temporaries(dir).empty());
}

TEST(HostileRoundTwo, AFifoIsRefusedAsInputAndAsOutput)
{
  const TempDir dir;
  const std::string input = gridCloud(dir);
  const std::string fifo_in = dir.path("fifo.pcd"), fifo_out = dir.path("fifo.ply");
  ASSERT_EQ(::mkfifo(fifo_in.c_str(), 0600), 0);
  ASSERT_EQ(::mkfifo(fifo_out.c_str(), 0600), 0);
  // timeout ends a hang with 124: the refusal must come first.
  for (const std::string& cmd : { "timeout 60 " + tool + " " + fifo_in + " -q",
                                  "timeout 60 " + tool + " " + fifo_in + " -q --tile-size 0",
                                  "timeout 60 " + viewer + " " + fifo_in + " --exit" }) {
    const ToolRun r = runCommand(cmd);
    EXPECT_EQ(r.code, 4) << cmd << "\n" << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("it is a FIFO, not a regular file."), std::string::npos) << r.err;
  }
  for (const std::string& extra : { std::string(), std::string(" --tile-size 0") }) {
    const ToolRun r = runCommand("timeout 60 " + tool + " " + input + " -q -o " + fifo_out + extra);
    EXPECT_EQ(r.code, 10) << extra << "\n" << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("is a FIFO, not a regular file"), std::string::npos) << r.err;
    struct stat st;
    ASSERT_EQ(::lstat(fifo_out.c_str(), &st), 0);
    EXPECT_TRUE(S_ISFIFO(st.st_mode)) << "the FIFO was replaced";
  }
  EXPECT_TRUE(temporaries(dir).empty());
}

TEST(HostileRoundTwo, TinyNumbersAreShownAsTheyWereGiven)
{
  const TempDir dir;
  // A sphere of radius 1e-30: its squared distances underflow float.
  pcl::PointCloud<pcl::PointXYZ> sphere;
  for (int i = 0; i < 500; ++i) {
    const double z = 1.0 - 2.0 * (i + 0.5) / 500, r = std::sqrt(1.0 - z * z), t = 2.399 * i;
    sphere.push_back(pcl::PointXYZ(static_cast<float>(1e-30 * r * std::cos(t)),
                                   static_cast<float>(1e-30 * r * std::sin(t)),
                                   static_cast<float>(1e-30 * z)));
  }
  const std::string tiny = dir.path("tiny.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(tiny, sphere), 0);
  for (const std::string& extra : { std::string(), " --tile-size 0 -o " + dir.path("t.ply") }) {
    const ToolRun r = runCommand(tool + " " + tiny + " -q" + extra);
    EXPECT_EQ(r.code, 7) << extra << "\n" << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("too small for float arithmetic"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("degenerate"), std::string::npos) << r.err;
  }
  const ToolRun r = runCommand(tool + " " + gridCloud(dir) + " -q --radius 1e-31");
  EXPECT_EQ(r.code, 7) << r.err;
  EXPECT_NE(r.err.find("--radius 1e-31"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("0.000000"), std::string::npos) << r.err;
  EXPECT_TRUE(temporaries(dir).empty());
}

namespace {

/** A binary little-endian PLY of ten vertices with `extra` header lines before the element. */
std::string
tenVertexPLY(const std::string& extra)
{
  std::string s = "ply\nformat binary_little_endian 1.0\n" + extra +
                  "element vertex 10\nproperty float x\nproperty float y\nproperty float z\n"
                  "end_header\n";
  for (int i = 0; i < 10; ++i) {
    const float p[3] = { 0.1f * (i % 5), 0.17f * (i / 5), 0.01f * (i % 3) };
    s.append(reinterpret_cast<const char*>(p), sizeof p);
  }
  return s;
}

/** The run must end with `code` and one line holding `says`, under a bounded address space. */
void
expectRefused(const std::string& args, int code, const std::string& says)
{
  // A child's address space of 2 GB: a file that made the tool allocate by its claims fails.
  const std::string limit = "ulimit -v 2000000; ";
  for (const std::string& extra : { std::string(), std::string(" --tile-size 0") }) {
    const ToolRun r = runCommand(limit + "timeout 120 " + tool + " " + args + " -q" + extra);
    EXPECT_EQ(r.code, code) << args << extra << "\n" << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find(says), std::string::npos) << args << extra << "\n" << r.err;
  }
}

} // namespace

TEST(HostileRoundTwo, PlyObjInfoSizesMustBeTheVertexCount)
{
#ifdef PCL_RIBBONS_SANITIZED
  GTEST_SKIP() << "AddressSanitizer reserves terabytes of address space: ulimit -v cannot apply";
#endif
  const TempDir dir;
  const std::pair<const char*, const char*> sizes[] = {
    { "2147437308", "2147529989" }, { "20000", "10000" }, { "2000", "1000" }, { "-5", "3" }
  };
  for (const auto& [cols, rows] : sizes) {
    const std::string path = write(dir,
                                   "obj_info.ply",
                                   tenVertexPLY("obj_info num_cols " + std::string(cols) +
                                                "\nobj_info num_rows " + rows + "\n"));
    expectRefused(path, 4, "obj_info num_");
    const ToolRun v = runCommand(viewer + " " + path + " --exit");
    EXPECT_EQ(v.code, 4) << cols << " x " << rows << "\n" << v.err;
  }
  // Sizes that are the vertex count are the organized cloud PCL writes: read as before.
  const std::string good =
    write(dir, "good.ply", tenVertexPLY("obj_info num_cols 5\nobj_info num_rows 2\n"));
  const ToolRun r = runCommand(tool + " " + good + " -q");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(temporaries(dir).empty());
}

TEST(HostileRoundTwo, BytesAfterTheDeclaredDataAreRefusedUnread)
{
#ifdef PCL_RIBBONS_SANITIZED
  GTEST_SKIP() << "AddressSanitizer reserves terabytes of address space: ulimit -v cannot apply";
#endif
  const TempDir dir;
  // Ten binary points and a sparse gigabyte after them (a few KB on disk).
  std::string pcd = "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
                    "COUNT 1 1 1\nWIDTH 10\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 10\n"
                    "DATA binary\n";
  const std::string ply = tenVertexPLY("");
  pcd += ply.substr(ply.size() - 120);
  const std::string tail_pcd = write(dir, "tail.pcd", pcd);
  const std::string tail_ply = write(dir, "tail.ply", ply);
  ASSERT_EQ(::truncate(tail_pcd.c_str(), 1 << 30), 0);
  ASSERT_EQ(::truncate(tail_ply.c_str(), 1 << 30), 0);
  expectRefused(tail_pcd, 4, "bytes after the 120 bytes of data its header declares");
  expectRefused(tail_ply, 4, "bytes after the 120 bytes of data its header declares");
  // A compressed PCD whose size word claims 4,000,000,000 bytes, over a sparse file that long.
  std::string packed = read(gridCloud(dir));
  {
    pcl::PointCloud<pcl::PointXYZ> c;
    pcl::io::loadPCDFile(gridCloud(dir), c);
    pcl::io::savePCDFileBinaryCompressed(dir.path("packed.pcd"), c);
    packed = read(dir.path("packed.pcd"));
  }
  const std::size_t data_at = packed.find("DATA binary_compressed\n") + 23;
  ASSERT_LT(data_at, packed.size());
  const std::uint32_t claim = 4000000000u;
  packed.replace(data_at, 4, reinterpret_cast<const char*>(&claim), 4);
  const std::string sparse = write(dir, "claims.pcd", packed);
  ASSERT_EQ(::truncate(sparse.c_str(), static_cast<off_t>(data_at + 8 + claim)), 0);
  expectRefused(sparse, 4, "compressed size (4000000000 bytes)");
  EXPECT_TRUE(temporaries(dir).empty());
}

TEST(HostileRoundTwo, OutlierRemovalTakesRepeatedPointsOnce)
{
  // 100,000 copies of one point: each position is searched once, so the run ends (timeout: 120 s).
  const TempDir dir;
  pcl::PointCloud<pcl::PointXYZ> same(100000, 1, pcl::PointXYZ(0.5f, 0.5f, 0.5f));
  const std::string path = dir.path("same.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(path, same), 0);
  const ToolRun r = runCommand("timeout 120 " + tool + " " + path + " -q --remove-outliers 1");
  EXPECT_EQ(r.code, 7) << r.err;
  EXPECT_NE(r.err.find("all the cloud's points are identical"), std::string::npos) << r.err;
}

TEST(HostileRoundTwo, ATileSizeGivingTooManyTilesIsRefusedWithTheLeastSize)
{
  const TempDir dir;
  pcl::PointCloud<pcl::PointXYZ> c;
  for (int i = 0; i < 20000; ++i)
    c.push_back(pcl::PointXYZ(0.01f * (i % 200), 0.01f * (i / 200), 0.001f * (i % 7)));
  const std::string path = dir.path("plane.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(path, c), 0);
  const ToolRun r = runCommand("timeout 120 " + tool + " " + path + " -q --tile-size 0.002 -o " +
                               dir.path("t.ply"));
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_EQ(lines(r.err), 1) << r.err;
  const auto at = r.err.find("the least tile size for it is ");
  ASSERT_NE(at, std::string::npos) << r.err;
  const std::string printed = r.err.substr(at + 30, r.err.find(' ', at + 30) - (at + 30));
  const double least = std::atof(printed.c_str());
  EXPECT_GT(least, 0.002);
  EXPECT_FALSE(exists(dir.path("t.ply")));
  // The least size is accepted.
  const ToolRun ok = runCommand("timeout 300 " + tool + " " + path + " -q --tile-size " + printed +
                                " -o " + dir.path("t.ply"));
  EXPECT_EQ(ok.code, 0) << ok.err;
  EXPECT_TRUE(temporaries(dir).empty());
}

TEST(HostileRoundTwo, ATiledRunLargerThanTheMemoryIsRefusedBeforeTheCloudIsRead)
{
#ifdef PCL_RIBBONS_SANITIZED
  GTEST_SKIP() << "AddressSanitizer reserves terabytes of address space: ulimit -v cannot apply";
#endif
  // A binary PCD of 20M points (a sparse file: 240 MB that take no disk). Whatever its tiles, a
  // tiled run of it keeps the whole cloud's arrays while it links, about 2.4 GB: under a 1.5 GB
  // address space it is refused up front, with or without --tile-size, not after its rounds.
  const TempDir dir;
  const std::string input = dir.path("big.pcd");
  constexpr std::uintmax_t points = 20000000;
  {
    std::ofstream f(input, std::ios::binary);
    f << "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH "
      << points << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << points << "\nDATA binary\n";
  }
  std::filesystem::resize_file(input, std::filesystem::file_size(input) + 12 * points);
  const std::string out = dir.path("t.ply");
  for (const char* tiles : { "", " --tile-size 0" }) {
    const ToolRun r =
      runCommand("ulimit -v 1500000; timeout 120 " + tool + " " + input + " -q -o " + out + tiles);
    EXPECT_EQ(r.code, 13) << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("not enough memory for 20000000 points in tiles"), std::string::npos)
      << r.err;
    EXPECT_FALSE(exists(out));
    EXPECT_TRUE(temporaries(dir).empty());
  }
  // Where the machine has the memory but --memory is below that floor, the run says so and runs:
  // 90,000 points keep about 10.8 MB, over --memory 0.01.
  pcl::PointCloud<pcl::PointXYZ> c;
  for (int j = 0; j < 300; ++j)
    for (int i = 0; i < 300; ++i)
      c.push_back(pcl::PointXYZ(0.01f * i, 0.017f * j, 0.001f * ((i * 7 + j * 3) % 5)));
  const std::string grid = dir.path("grid.pcd");
  pcl::io::savePCDFileBinary(grid, c);
  const ToolRun r = runCommand("(" + tool + " " + grid + " --memory 0.01 -o " + out + " 1>&2)");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("90000 points in tiles need about 0.01 GB whatever the tile size"),
            std::string::npos)
    << r.err;
  EXPECT_TRUE(exists(out));
}

TEST(HostileRoundTwo, APictureLargerThanTheMemoryIsRefusedBeforeTheCloudIsRead)
{
#ifdef PCL_RIBBONS_SANITIZED
  GTEST_SKIP() << "AddressSanitizer reserves terabytes of address space: ulimit -v cannot apply";
#endif
  const TempDir dir;
  const std::string input = gridCloud(dir);
  const std::string limit = "ulimit -v 3000000; ";
  const std::string png = dir.path("p.png");
  for (const char* tiles : { "", " --tile-size 0" }) {
    const ToolRun r =
      runCommand(limit + tool + " " + input + " -q --png " + png + " --size 16384x16384" + tiles);
    EXPECT_EQ(r.code, 13) << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("not enough memory for a 16384 x 16384 picture"), std::string::npos)
      << r.err;
    EXPECT_FALSE(exists(png));
    EXPECT_TRUE(temporaries(dir).empty());
  }
  // A picture of the default size fits in the same limit.
  const ToolRun ok = runCommand(limit + tool + " " + input + " -q --png " + png);
  EXPECT_EQ(ok.code, 0) << ok.err;
  EXPECT_TRUE(exists(png));
}
