// The tiled pipeline (tiled_ribbons.h, docs/design.md "Tiles") against one piece.
#include <array>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <cstring>
#include <limits>
#include <condition_variable>
#include <map>
#include <mutex>
#include <thread>

#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <gtest/gtest.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/ribbon_io.h>
#include <pcl_ribbons/ribbon_statistics.h>
#include <pcl_ribbons/tiled_ribbons.h>

#include "pipeline.h"
#include "quality_clouds.h"
#include "temp_dir.h"
#include "test_clouds.h"

namespace {

using namespace pcl_ribbons;

/**
 * Reads `source` from its start in blocks of `block` rows: the rows read, and how many values
 * `wrong(row, axis, value)` calls wrong.
 */
template<typename Wrong>
std::pair<std::size_t, std::size_t>
readAndCountWrong(PointSource& source, std::size_t block, Wrong&& wrong)
{
  source.rewind();
  std::vector<float> xyz(3 * block);
  std::size_t row = 0, bad = 0;
  for (std::size_t n; (n = source.read(xyz.data(), block)) > 0; row += n)
    for (std::size_t i = 0; i < n; ++i)
      for (int a = 0; a < 3; ++a)
        bad += wrong(row + i, a, xyz[3 * i + a]) ? 1 : 0;
  return { row, bad };
}

/** Keeps what computeTiledRibbons writes. */
struct MemoryWriter : TiledRibbonWriter
{
  std::vector<FrameRow> rows;
  std::vector<std::pair<RibbonDirection, std::vector<index_t>>> ribbons;
  std::uint64_t promised_rows = 0, promised_ribbons = 0;
  bool committed = false;

  void begin(std::uint64_t r, std::uint64_t rb) override
  {
    promised_rows = r;
    promised_ribbons = rb;
  }
  void frames(const FrameRow* f, std::size_t n) override { rows.insert(rows.end(), f, f + n); }
  void ribbon(RibbonDirection d, const index_t* r, std::size_t n) override
  {
    ribbons.emplace_back(d, std::vector<index_t>(r, r + n));
  }
  void commit() override { committed = true; }
};

TiledResult
runTiled(const pcl::PointCloud<pcl::PointXYZ>& cloud,
         double tile,
         std::uint64_t seed,
         thread_count threads,
         MemoryWriter& out,
         bool reject_strays = true,
         bool reuse_tile_pages = false)
{
  pcl::PCLPointCloud2 c2;
  pcl::toPCLPointCloud2(cloud, c2);
  CloudPointSource source(c2);
  TiledParams p;
  p.tile_size = tile;
  p.estimation.links.seed = seed;
  p.linker.seed = seed;
  p.estimation.threads = threads;
  p.estimation.reject_strays = reject_strays;
  p.reuse_tile_pages = reuse_tile_pages;
  return computeTiledRibbons(source, p, out);
}

/** The u- or v-set of a tiled result as a RibbonSet over rows, and the rows as a graph. */
RibbonGraph
graphOf(const MemoryWriter& w)
{
  RibbonGraph g;
  g.resizeIdentity(w.rows.size());
  for (std::size_t r = 0; r < w.rows.size(); ++r) {
    const FrameRow& f = w.rows[r];
    g.xyz[r] = Eigen::Vector3f(f.x, f.y, f.z);
    g.scale[r] = f.scale;
    g.valid[r] = f.valid;
  }
  return g;
}

RibbonSet
setOf(const MemoryWriter& w, RibbonDirection d)
{
  RibbonSet s;
  s.reset(d, w.rows.size());
  for (const auto& [dir, rib] : w.ribbons)
    if (dir == d)
      s.append(rib.data(), rib.size());
  return s;
}

const pcl::PointCloud<pcl::PointXYZ>::Ptr&
bunny200k()
{
  static const auto cloud = quality_clouds::randomResampling(
    std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", 200000);
  return cloud;
}

constexpr double tile = 0.05; // bun_zipper is about 0.16 x 0.15 x 0.12: 26 tiles

TEST(TiledRibbons, AgainstOnePieceOnTwoHundredThousandPointsInManyTiles)
{
  const auto& cloud = bunny200k();
  ASSERT_EQ(cloud->size(), 200000u);
  double length[2] = { 0, 0 }, turning[2] = { 0, 0 }, singles[2] = { 0, 0 };
  const std::uint64_t seeds[] = { 1, 2, 3, 4, 5, 6, 7, 8 };
  for (const std::uint64_t seed : seeds) {
    MemoryWriter w;
    const TiledResult r = runTiled(*cloud, tile, seed, 2, w);
    ASSERT_TRUE(w.committed);
    ASSERT_EQ(w.rows.size(), cloud->size());
    ASSERT_EQ(w.ribbons.size(), w.promised_ribbons);
    EXPECT_GE(r.tiles, 8u);
    EXPECT_EQ(r.inexact_points, 0u);
    const pipeline::Estimated one = pipeline::estimate(cloud, seed);
    const RibbonGraph& og = *one.graph;

    // Frames: every point sees the same neighbours as in one piece (distances rounded alike:
    // the search is centred on the whole cloud), so the same PCA frame (normal up to its sign,
    // H_p, surface variation), borders or not; Alg. 1 turns u and v differently.
    std::size_t differ = 0, valid = 0;
    for (std::size_t row = 0; row < w.rows.size(); ++row) {
      const FrameRow& f = w.rows[row];
      const auto& o = one.frames[row];
      ASSERT_EQ(f.valid, o.valid) << row;
      if (!f.valid)
        continue;
      ++valid;
      // To the bit: the normal (up to its sign), H_p and the surface variation.
      const float sign =
        f.normal[0] * o.normal_x + f.normal[1] * o.normal_y + f.normal[2] * o.normal_z < 0.f ? -1.f
                                                                                             : 1.f;
      differ += f.normal[0] != sign * o.normal_x || f.normal[1] != sign * o.normal_y ||
                f.normal[2] != sign * o.normal_z || f.scale != o.scale ||
                f.curvature != o.curvature;
    }
    EXPECT_EQ(differ, 0u) << "of " << valid;
    EXPECT_EQ(r.valid, valid);

    // Each set partitions the valid points; links name valid points; some cross tiles.
    for (const RibbonDirection d : { RibbonDirection::u, RibbonDirection::v }) {
      std::vector<int> seen(w.rows.size(), 0);
      for (const auto& [dir, rib] : w.ribbons)
        if (dir == d)
          for (const index_t p : rib)
            ++seen[static_cast<std::size_t>(p)];
      for (std::size_t row = 0; row < w.rows.size(); ++row)
        ASSERT_EQ(seen[row], w.rows[row].valid ? 1 : 0) << row;
    }
    Eigen::Vector3f lo = cloud->getMatrixXfMap(3, 4, 0).rowwise().minCoeff();
    auto tileOf = [&](index_t row) {
      const FrameRow& f = w.rows[static_cast<std::size_t>(row)];
      const Eigen::Vector3f p(f.x, f.y, f.z);
      const Eigen::Array3i c = ((p - lo).array() / float(tile)).floor().cast<int>();
      return std::make_tuple(c.x(), c.y(), c.z());
    };
    std::uint64_t across = 0;
    for (std::size_t row = 0; row < w.rows.size(); ++row) {
      const FrameRow& f = w.rows[row];
      if (!f.valid)
        continue;
      for (const index_t l : { f.left, f.right, f.up, f.down }) {
        ASSERT_TRUE(w.rows[static_cast<std::size_t>(l)].valid);
        across += tileOf(l) != tileOf(static_cast<index_t>(row));
      }
    }
    EXPECT_GT(across, cloud->size() / 100);
    // Counted by the run by tile: the same links (a point within float rounding of a tile's face
    // may be counted on the other side).
    EXPECT_NEAR(double(r.cross_tile_links), double(across), 0.001 * double(across));
    EXPECT_GT(r.claimed_links, 0u);

    // The ribbons' statistics, tiled and in one piece.
    const RibbonGraph tg = graphOf(w);
    for (int d = 0; d < 2; ++d) {
      const RibbonDirection dir = d == 0 ? RibbonDirection::u : RibbonDirection::v;
      const RibbonStatistics t = computeRibbonStatistics(setOf(w, dir), tg);
      const RibbonStatistics o = computeRibbonStatistics(*pipeline::link(og, dir), og);
      length[0] += t.weighted_mean_length;
      length[1] += o.weighted_mean_length;
      turning[0] += t.turning_angle_deg_mean;
      turning[1] += o.turning_angle_deg_mean;
      singles[0] += t.singleton_fraction;
      singles[1] += o.singleton_fraction;
    }
  }
  const double n = 2.0 * std::size(seeds);
  EXPECT_NEAR(length[0] / length[1], 1.0, 0.03)
    << "mean length tiled " << length[0] / n << ", one piece " << length[1] / n;
  EXPECT_NEAR(turning[0] / turning[1], 1.0, 0.03)
    << "mean turning tiled " << turning[0] / n << ", one piece " << turning[1] / n;
  // Singletons are under 1% of the points, where 3% of it (0.02 points) is below what the seed
  // changes: within 0.1 percentage points.
  EXPECT_NEAR(singles[0] / n, singles[1] / n, 0.001);
}

TEST(TiledRibbons, SameResultForAnyThreadCount)
{
  // With 1% strays (the cloud's median H_p is taken in parallel, strays judged in each tile).
  const auto cloud =
    quality_clouds::withStrays(*quality_clouds::randomResampling(
                                 std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", 60000, 3),
                               0.01);
  MemoryWriter one, two;
  EXPECT_GT(runTiled(*cloud, tile, 7, 1, one).estimation.strays, 300u);
  runTiled(*cloud, tile, 7, 2, two);
  ASSERT_EQ(one.rows.size(), two.rows.size());
  EXPECT_EQ(std::memcmp(one.rows.data(), two.rows.data(), one.rows.size() * sizeof(FrameRow)), 0);
  EXPECT_EQ(one.ribbons, two.ribbons);
}

TEST(TiledRibbons, TilesOnReusedPagesGiveTheSameBytes)
{
  // With the heap kept from tile to tile a tile's buffers land on what another tile (here also
  // another cloud's run) left there, not on fresh zeroed pages: nothing may read them unwritten.
  const std::string bunny = std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply";
  const auto cloud = quality_clouds::randomResampling(bunny, 60000, 3);
  const auto other = quality_clouds::randomResampling(bunny, 80000, 5);
  MemoryWriter fresh, before, reused;
  runTiled(*cloud, tile, 7, 2, fresh);
  runTiled(*other, tile, 9, 2, before, true, true);
  const TiledResult r = runTiled(*cloud, tile, 7, 2, reused, true, true);
  EXPECT_GE(r.tiles, 8u);
  ASSERT_EQ(fresh.rows.size(), reused.rows.size());
  EXPECT_EQ(
    std::memcmp(fresh.rows.data(), reused.rows.data(), fresh.rows.size() * sizeof(FrameRow)), 0);
  EXPECT_EQ(fresh.ribbons, reused.ribbons);
}

/**
 * 1% strays in the box of 60,000 points on the bunny's faces, appended after them (the scan has no
 * collinear or duplicate point).
 */
constexpr std::size_t stray_surface = 60000;

pcl::PointCloud<pcl::PointXYZ>::Ptr
cloudWithStrays()
{
  return quality_clouds::withStrays(
    *quality_clouds::randomResampling(
      std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", stray_surface, 3),
    0.01);
}

TEST(TiledRibbons, StraysHaveNoFrameAsInOnePiece)
{
  // Each tile judges its own against its own median H_p: nearly the same rows as in one piece, no
  // surface point, and no link names a stray.
  const std::size_t surface = stray_surface;
  const auto cloud = cloudWithStrays();
  const pipeline::Estimated one = pipeline::estimate(cloud, 7);
  MemoryWriter w;
  const TiledResult r = runTiled(*cloud, tile, 7, 2, w);
  ASSERT_EQ(w.rows.size(), cloud->size());
  EXPECT_GE(r.tiles, 8u);
  std::size_t one_strays = 0, tiled_strays = 0, differ = 0, surface_lost = 0;
  for (std::size_t row = 0; row < w.rows.size(); ++row) {
    const bool o = !one.frames[row].valid, t = !w.rows[row].valid;
    one_strays += row >= surface && o;
    tiled_strays += row >= surface && t;
    differ += o != t;
    surface_lost += row < surface && t && !o;
    if (w.rows[row].valid) {
      for (const index_t l :
           { w.rows[row].left, w.rows[row].right, w.rows[row].up, w.rows[row].down })
        ASSERT_TRUE(w.rows[static_cast<std::size_t>(l)].valid) << row;
    }
  }
  EXPECT_GT(one_strays, cloud->size() - surface - (cloud->size() - surface) / 5); // over 80%
  EXPECT_EQ(r.estimation.strays, tiled_strays);
  // The strays' neighbours are searched on their own, not by widening a tile's halo for them
  // (which loaded 17 times the cloud's points in halos, and took 11 times as long).
  EXPECT_EQ(r.halo_widenings, 0u);
  EXPECT_LT(r.halo_points, 4 * cloud->size());
  EXPECT_EQ(r.inexact_points, 0u);
  EXPECT_EQ(surface_lost, 0u);
  EXPECT_LE(differ, (cloud->size() - surface) / 50) // 2% of the strays
    << "links taken out for strays: " << r.links_to_strays;
}

TEST(TiledRibbons, KeptStraysAreFramedInTiles)
{
  // Kept: every point framed.
  const auto cloud = cloudWithStrays();
  MemoryWriter kept;
  const TiledResult rk = runTiled(*cloud, tile, 7, 2, kept, false);
  EXPECT_EQ(rk.estimation.strays, 0u);
  EXPECT_EQ(rk.valid, cloud->size());
}

TEST(TiledRibbons, NonFiniteRowsAndAFarOutlierAreKeptInPlace)
{
  auto cloud = quality_clouds::randomResampling(
    std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", 30000, 4);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  (*cloud)[10].x = nan;
  (*cloud)[20].getVector3fMap() = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
  (*cloud)[30].getVector3fMap() = Eigen::Vector3f(100.f, 100.f, 100.f); // far from the rest
  MemoryWriter w;
  const TiledResult r = runTiled(*cloud, tile, 1, 2, w);
  ASSERT_EQ(w.rows.size(), cloud->size());
  EXPECT_EQ(r.points, cloud->size() - 2);
  for (const std::size_t row : { 10u, 20u }) {
    EXPECT_FALSE(w.rows[row].valid);
    EXPECT_TRUE(std::isnan(w.rows[row].x));
    EXPECT_EQ(w.rows[row].left, static_cast<index_t>(row));
  }
  EXPECT_EQ(w.rows[30].x, 100.f);
  EXPECT_GT(r.valid, cloud->size() * 99 / 100);
}

TEST(TiledRibbons, BadParametersAreRefusedWithASentence)
{
  const auto cloud = quality_clouds::randomResampling(
    std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", 1000, 4);
  MemoryWriter w;
  EXPECT_THROW(runTiled(*cloud, 0.0, 1, 1, w), InvalidInputError);
  EXPECT_THROW(runTiled(*cloud, 1e-9, 1, 1, w), InvalidInputError); // 10^8 tiles an axis
  pcl::PointCloud<pcl::PointXYZ> none;
  none.push_back(pcl::PointXYZ(std::numeric_limits<float>::quiet_NaN(), 0.f, 0.f));
  EXPECT_THROW(runTiled(none, 1.0, 1, 1, w), InvalidInputError);
  EXPECT_FALSE(w.committed);
}

/** 150,000 points on bun_zipper's faces, one of them NaN. */
pcl::PointCloud<pcl::PointXYZ>::Ptr
sourceCloud()
{
  auto cloud = quality_clouds::randomResampling(
    std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", 150000, 7);
  (*cloud)[5].x = std::numeric_limits<float>::quiet_NaN();
  return cloud;
}

TEST(TiledRibbons, FilePointSourceReadsBinaryAndCompressedPcdAndBinaryPlyBlockByBlock)
{
  const TempDir dir;
  const auto cloud = sourceCloud();
  const std::string binary = dir.path("source_binary.pcd"), packed = dir.path("source_packed.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(binary, *cloud), 0);
  ASSERT_EQ(pcl::io::savePCDFileBinaryCompressed(packed, *cloud), 0);
  const std::string ply = dir.path("source_binary.ply");
  ASSERT_EQ(pcl::io::savePLYFileBinary(ply, *cloud), 0);
  for (const std::string& path : { binary, packed, ply }) {
    ASSERT_TRUE(FilePointSource::canRead(path)) << path;
    FilePointSource source(path);
    ASSERT_EQ(source.rows(), cloud->size());
    for (int pass = 0; pass < 2; ++pass) { // read twice, as computeTiledRibbons does
      const auto [row, bad] = readAndCountWrong(source, 4096, [&](std::size_t r, int a, float got) {
        const float want = (*cloud)[r].data[a];
        return !(want == got || (std::isnan(want) && std::isnan(got)));
      });
      EXPECT_EQ(row, cloud->size()) << path;
      EXPECT_EQ(bad, 0u) << path;
    }
  }
}

TEST(TiledRibbons, EverySourceSeeksToAnyRowAndReadsOnFromThere)
{
  // What each process of a shared run does with its own rows (rowsOfRank): seek, then read on.
  // The rows and their normals from there must be the file's, forwards and backwards, in each
  // format, in memory and through PointSource's default seek (a rewind and rows dropped).
  const TempDir dir;
  const auto xyz = sourceCloud();
  pcl::PointCloud<pcl::PointNormal> cloud;
  for (std::size_t i = 0; i < xyz->size(); ++i) {
    pcl::PointNormal p;
    p.getVector3fMap() = (*xyz)[i].getVector3fMap();
    p.normal_x = 1e-3f * static_cast<float>(i % 1000);
    p.normal_y = -1.f;
    p.normal_z = static_cast<float>(i % 3);
    cloud.push_back(p);
  }
  const std::string binary = dir.path("seek.pcd"), packed = dir.path("seek_packed.pcd"),
                    ply = dir.path("seek.ply");
  ASSERT_EQ(pcl::io::savePCDFileBinary(binary, cloud), 0);
  ASSERT_EQ(pcl::io::savePCDFileBinaryCompressed(packed, cloud), 0);
  ASSERT_EQ(pcl::io::savePLYFileBinary(ply, cloud), 0);
  pcl::PCLPointCloud2 c2;
  pcl::toPCLPointCloud2(cloud, c2);
  /** A source with only rewind and read: seek is PointSource's own. */
  struct Plain : PointSource
  {
    explicit Plain(const pcl::PCLPointCloud2& c)
      : inner(c)
    {
    }
    CloudPointSource inner;
    std::uint64_t rows() const override { return inner.rows(); }
    void rewind() override { inner.rewind(); }
    std::size_t read(float* p, std::size_t max) override { return inner.read(p, max); }
  };
  std::vector<std::unique_ptr<PointSource>> sources;
  for (const std::string& path : { binary, packed, ply })
    sources.push_back(std::make_unique<FilePointSource>(path));
  sources.push_back(std::make_unique<CloudPointSource>(c2));
  sources.push_back(std::make_unique<Plain>(c2));
  const std::uint64_t n = cloud.size();
  std::vector<float> p(3 * 1000), nv(3 * 1000);
  for (std::size_t s = 0; s < sources.size(); ++s) {
    SCOPED_TRACE(s);
    PointSource& source = *sources[s];
    ASSERT_EQ(source.rows(), n);
    const bool normals = s != 4; // Plain reads no normals
    EXPECT_EQ(source.hasNormals(), normals);
    for (const std::uint64_t first : { std::uint64_t{ 77777 },
                                       std::uint64_t{ 0 },
                                       n - 1,
                                       std::uint64_t{ 4096 },
                                       std::uint64_t{ 1 },
                                       n,
                                       std::uint64_t{ 4095 } }) {
      SCOPED_TRACE(first);
      source.seek(first);
      std::uint64_t row = first, wrong = 0;
      for (std::size_t got; (got = source.readWithVectors(p.data(), nv.data(), nullptr, 1000)) > 0;)
        for (std::size_t i = 0; i < got; ++i, ++row) {
          const pcl::PointNormal& want = cloud[row];
          for (int a = 0; a < 3; ++a) {
            const float w = want.data[a];
            if (!(w == p[3 * i + a] || (std::isnan(w) && std::isnan(p[3 * i + a]))))
              ++wrong;
            if (normals && want.data_n[a] != nv[3 * i + a])
              ++wrong;
          }
        }
      EXPECT_EQ(row, n);
      EXPECT_EQ(wrong, 0u);
    }
  }
}

TEST(TiledRibbons, CompressedDataCutShortAreRefusedWithTheReason)
{
  const TempDir dir;
  const std::string packed = dir.path("source_packed.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinaryCompressed(packed, *sourceCloud()), 0);
  ASSERT_EQ(::truncate(packed.c_str(), 200000), 0);
  try {
    FilePointSource f(packed);
    ADD_FAILURE() << "truncated compressed data were opened";
  } catch (const RibbonFileError& e) {
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
  }
}

TEST(TiledRibbons, AnAsciiFileIsNotReadBlockByBlock)
{
  // The tool loads it whole.
  EXPECT_FALSE(FilePointSource::canRead(std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply"));
}

/** TileExchange between threads of this process: what MPI does between processes. */
class ThreadExchange
{
public:
  explicit ThreadExchange(int size)
    : parts_(static_cast<std::size_t>(size))
  {
  }

  struct Rank : TileExchange
  {
    ThreadExchange* shared;
    int r;
    int rank() const override { return r; }
    int size() const override { return static_cast<int>(shared->parts_.size()); }
    std::vector<char> allGather(const std::vector<char>& mine) override
    {
      return shared->gather(r, mine);
    }
  };

private:
  std::vector<char> gather(int r, const std::vector<char>& mine)
  {
    std::unique_lock<std::mutex> lock(m_);
    const int generation = generation_;
    parts_[static_cast<std::size_t>(r)] = mine;
    if (++arrived_ == static_cast<int>(parts_.size())) {
      all_.clear();
      for (const auto& p : parts_)
        all_.insert(all_.end(), p.begin(), p.end());
      arrived_ = 0;
      ++generation_;
      cv_.notify_all();
    }
    else
      cv_.wait(lock, [&] { return generation_ != generation; });
    return all_;
  }

  std::mutex m_;
  std::condition_variable cv_;
  std::vector<std::vector<char>> parts_;
  std::vector<char> all_;
  int arrived_ = 0, generation_ = 0;
};

/** `got` committed the rows and ribbons of `want`, byte for byte. */
void
expectTheSameWrites(const MemoryWriter& got, const MemoryWriter& want)
{
  ASSERT_TRUE(got.committed);
  ASSERT_EQ(got.rows.size(), want.rows.size());
  EXPECT_EQ(std::memcmp(got.rows.data(), want.rows.data(), want.rows.size() * sizeof(FrameRow)), 0);
  EXPECT_EQ(got.ribbons, want.ribbons);
}

/** f(exchange, r) on `ranks` threads at once, each rank r of one ThreadExchange. */
template<typename F>
void
onRanks(int ranks, F&& f)
{
  ThreadExchange shared(ranks);
  std::vector<std::thread> threads;
  for (int r = 0; r < ranks; ++r)
    threads.emplace_back([&, r] {
      ThreadExchange::Rank rank;
      rank.shared = &shared;
      rank.r = r;
      f(rank, static_cast<std::size_t>(r));
    });
  for (auto& t : threads)
    t.join();
}

/**
 * computeTiledRibbons on `ranks` threads that share the tiles as processes would (ThreadExchange),
 * seed 3, one thread each (or `threads[r]` for rank r, and `tail` threads for rank 0 once the
 * others are done): each rank's result, its writes in `writers`.
 */
std::vector<TiledResult>
runShared(const pcl::PointCloud<pcl::PointXYZ>& cloud,
          int ranks,
          std::vector<MemoryWriter>& writers,
          const std::vector<int>& threads = {},
          int tail = 0)
{
  pcl::PCLPointCloud2 c2;
  pcl::toPCLPointCloud2(cloud, c2);
  writers = std::vector<MemoryWriter>(static_cast<std::size_t>(ranks));
  std::vector<TiledResult> results(static_cast<std::size_t>(ranks));
  onRanks(ranks, [&](TileExchange& rank, std::size_t r) {
    CloudPointSource source(c2);
    TiledParams p;
    p.tile_size = tile;
    p.estimation.links.seed = p.linker.seed = 3;
    p.estimation.threads = threads.empty() ? 1 : static_cast<thread_count>(threads[r]);
    p.tail_threads = r == 0 ? tail : 0;
    p.exchange = &rank;
    results[r] = computeTiledRibbons(source, p, writers[r]);
  });
  return results;
}

TEST(TiledRibbons, RanksOfDifferentThreadCountsGiveOneProcesssBytes)
{
  // Each rank's batch of tiles to gather would follow its threads (one exchange a batch): the
  // ranks take the least. Rank 0 then writes on more threads than it estimated with.
  const auto cloud = quality_clouds::randomResampling(
    std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", 60000, 6);
  MemoryWriter alone;
  runTiled(*cloud, tile, 3, 1, alone);
  std::vector<MemoryWriter> writers;
  const std::vector<TiledResult> results = runShared(*cloud, 3, writers, { 1, 3, 2 }, 4);
  EXPECT_GE(results[0].tiles, 8u);
  expectTheSameWrites(writers[0], alone);
}

TEST(TiledRibbons, TilesSharedAmongThreeProcessesGiveTheSameResult)
{
  // With 1% strays: their decisions (and the links taken out for them) are the same too.
  const auto cloud =
    quality_clouds::withStrays(*quality_clouds::randomResampling(
                                 std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", 60000, 6),
                               0.01);
  MemoryWriter alone;
  const TiledResult one = runTiled(*cloud, tile, 3, 1, alone);
  EXPECT_GT(one.estimation.strays, 300u);

  std::vector<MemoryWriter> writers;
  const std::vector<TiledResult> results = runShared(*cloud, 3, writers);
  ASSERT_TRUE(writers[0].committed);
  EXPECT_FALSE(writers[1].committed); // only rank 0 writes
  EXPECT_TRUE(writers[2].rows.empty());
  ASSERT_EQ(writers[0].rows.size(), alone.rows.size());
  EXPECT_EQ(
    std::memcmp(writers[0].rows.data(), alone.rows.data(), alone.rows.size() * sizeof(FrameRow)),
    0);
  EXPECT_EQ(writers[0].ribbons, alone.ribbons);
  EXPECT_EQ(results[0].valid, results[1].valid);
  EXPECT_EQ(results[0].estimation.strays, one.estimation.strays);
  EXPECT_EQ(results[2].estimation.strays, one.estimation.strays);
  EXPECT_GT(results[0].claimed_links, 0u);
}

TEST(TiledRibbons, RankOneLinksTheVRibbonsAndRankZeroWritesOneProcesssBytes)
{
  // Two and three processes: rank 1 links the v-ribbons while rank 0 links the u-ribbons, and
  // rank 0 writes them with the rows as one process does; a third rank links nothing.
  const auto cloud = quality_clouds::randomResampling(
    std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", 60000, 6);
  MemoryWriter alone;
  const TiledResult one = runTiled(*cloud, tile, 3, 1, alone);
  ASSERT_GT(one.v.ribbons, 0u);
  for (const int ranks : { 2, 3 }) {
    SCOPED_TRACE(std::to_string(ranks) + " ranks");
    std::vector<MemoryWriter> writers;
    const std::vector<TiledResult> results = runShared(*cloud, ranks, writers);
    expectTheSameWrites(writers[0], alone);
    EXPECT_EQ(writers[0].promised_ribbons, alone.promised_ribbons);
    const TiledResult& r0 = results[0];
    EXPECT_EQ(r0.v.ribbons, one.v.ribbons);
    EXPECT_EQ(r0.v.weighted_mean_length, one.v.weighted_mean_length);
    EXPECT_EQ(r0.v.step_over_h_p95, one.v.step_over_h_p95);
    EXPECT_EQ(r0.u.turning_angle_deg_mean, one.u.turning_angle_deg_mean);
    EXPECT_EQ(r0.uv_abs_cos, one.uv_abs_cos);
    EXPECT_EQ(r0.cross_tile_links, one.cross_tile_links);
    // Rank 1 linked the v-set (its statistics are its own), not the u-set.
    EXPECT_EQ(results[1].v.ribbons, one.v.ribbons);
    EXPECT_EQ(results[1].u.ribbons, 0u);
    EXPECT_FALSE(writers[1].committed);
    if (ranks == 3) {
      EXPECT_EQ(results[2].v.ribbons + results[2].u.ribbons, 0u);
    }
  }
}

/** A source in memory that counts the rows read from it, and forwards seek(). */
struct RowCounting : PointSource
{
  CloudPointSource& inner;
  std::uint64_t rows_read = 0;
  int seeks = 0;
  explicit RowCounting(CloudPointSource& s)
    : inner(s)
  {
  }
  std::uint64_t rows() const override { return inner.rows(); }
  void rewind() override { inner.rewind(); }
  void seek(std::uint64_t row) override
  {
    ++seeks;
    inner.seek(row);
  }
  std::size_t read(float* xyz, std::size_t max) override
  {
    return readWithVectors(xyz, nullptr, nullptr, max);
  }
  bool hasNormals() const override { return inner.hasNormals(); }
  std::size_t readWithVectors(float* xyz, float* normals, float* directions, std::size_t max) override
  {
    const std::size_t n = inner.readWithVectors(xyz, normals, directions, max);
    rows_read += n;
    return n;
  }
};

TEST(TiledRibbons, EachProcessReadsItsOwnRowsAndAllGetOneProcesssBytes)
{
  // Three processes with given normals and automatic tiles: each reads its third of the rows in
  // each of its three passes (the tile size's two, the binning), the tiles' points and given
  // normals are gathered from all, and rank 0 writes one process's bytes for that tile size.
  const auto xyz = quality_clouds::randomResampling(
    std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", 60000, 8);
  pcl::PointCloud<pcl::PointNormal> cloud;
  const Eigen::Vector3f centre(-0.03f, 0.1f, 0.0f);
  for (const auto& q : *xyz) {
    pcl::PointNormal p;
    p.getVector3fMap() = q.getVector3fMap();
    p.getNormalVector3fMap() = (q.getVector3fMap() - centre).normalized();
    cloud.push_back(p);
  }
  pcl::PCLPointCloud2 c2;
  pcl::toPCLPointCloud2(cloud, c2);
  const double memory = 120.0 * double(cloud.size()) + 40.0 * double(cloud.size());
  auto params = [&](double tile_size) {
    TiledParams p;
    p.tile_size = tile_size;
    p.estimation.links.seed = p.linker.seed = 3;
    p.estimation.threads = 1;
    p.estimation.use_input_normals = true;
    return p;
  };
  constexpr int ranks = 3;
  std::vector<MemoryWriter> writers(ranks);
  std::vector<std::uint64_t> rows_read(ranks);
  std::vector<double> sizes(ranks);
  std::vector<int> seeks(ranks);
  onRanks(ranks, [&](TileExchange& rank, std::size_t r) {
    CloudPointSource inner(c2);
    RowCounting source(inner);
    SourceBounds bounds;
    TiledParams p = params(automaticTileSize(source, memory, bounds, 1, &rank));
    p.bounds = &bounds;
    p.exchange = &rank;
    computeTiledRibbons(source, p, writers[r]);
    sizes[r] = p.tile_size;
    rows_read[r] = source.rows_read;
    seeks[r] = source.seeks;
  });
  for (int r = 0; r < ranks; ++r) {
    SCOPED_TRACE("rank " + std::to_string(r));
    EXPECT_EQ(sizes[static_cast<std::size_t>(r)], sizes[0]);
    EXPECT_EQ(rows_read[static_cast<std::size_t>(r)],
              3 * rowsOfRank(cloud.size(), r, ranks).count);
    EXPECT_EQ(seeks[static_cast<std::size_t>(r)], r == 0 ? 0 : 3);
  }
  EXPECT_EQ(rows_read[0] + rows_read[1] + rows_read[2], 3 * cloud.size());

  CloudPointSource one_source(c2);
  MemoryWriter alone;
  const TiledResult one = computeTiledRibbons(one_source, params(sizes[0]), alone);
  EXPECT_GT(one.tiles, 3u);
  expectTheSameWrites(writers[0], alone);
}

TEST(TiledRibbons, RowsOfRanksFollowEachOtherAndCoverTheSource)
{
  for (const std::uint64_t rows : { std::uint64_t{ 0 }, std::uint64_t{ 1 }, std::uint64_t{ 7 },
                                    std::uint64_t{ 1000003 }, ~std::uint64_t{ 0 } / 2 })
    for (const int ranks : { 1, 2, 3, 16 }) {
      std::uint64_t next = 0, most = 0, least = ~std::uint64_t{ 0 };
      for (int r = 0; r < ranks; ++r) {
        const RowRange g = rowsOfRank(rows, r, ranks);
        EXPECT_EQ(g.first, next);
        next += g.count;
        most = std::max(most, g.count);
        least = std::min(least, g.count);
      }
      EXPECT_EQ(next, rows);
      EXPECT_LE(most - least, 1u);
    }
}

/** A source whose second pass fails half-way, as a disk or a network file system can. */
struct FailingSource : PointSource
{
  const pcl::PointCloud<pcl::PointXYZ>& cloud;
  std::size_t next = 0;
  int passes = 0;
  explicit FailingSource(const pcl::PointCloud<pcl::PointXYZ>& c)
    : cloud(c)
  {
  }
  std::uint64_t rows() const override { return cloud.size(); }
  void rewind() override
  {
    next = 0;
    ++passes;
  }
  std::size_t read(float* xyz, std::size_t max) override
  {
    if (passes == 2 && next > cloud.size() / 2)
      throw RibbonFileError("the cloud cannot be read after point " + std::to_string(next) + ".");
    const std::size_t n = std::min(max, cloud.size() - next);
    for (std::size_t i = 0; i < n; ++i)
      for (int a = 0; a < 3; ++a)
        xyz[3 * i + a] = cloud[next + i].data[a];
    next += n;
    return n;
  }
};

TEST(TiledRibbons, TheAutomaticSizesBoundsSpareTheRunItsFirstRead)
{
  // automaticTileSize reads the source twice and computeTiledRibbons twice; given the bounds of
  // the first, the run reads it once: three reads in all, and the same rows and ribbons.
  const auto cloud = quality_clouds::randomResampling(
    std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", 60000, 4);
  struct Counting : PointSource
  {
    pcl::PCLPointCloud2 c2;
    std::unique_ptr<CloudPointSource> inner;
    int passes = 0;
    explicit Counting(const pcl::PointCloud<pcl::PointXYZ>& c)
    {
      pcl::toPCLPointCloud2(c, c2);
      inner = std::make_unique<CloudPointSource>(c2);
    }
    std::uint64_t rows() const override { return inner->rows(); }
    void rewind() override
    {
      ++passes;
      inner->rewind();
    }
    std::size_t read(float* xyz, std::size_t max) override { return inner->read(xyz, max); }
  };
  const double memory = 120.0 * static_cast<double>(cloud->size()) + 40.0 * 60000; // several tiles
  MemoryWriter with, without;
  Counting a(*cloud), b(*cloud);
  SourceBounds bounds;
  TiledParams p;
  p.tile_size = automaticTileSize(a, memory, bounds);
  p.bounds = &bounds;
  const TiledResult ra = computeTiledRibbons(a, p, with);
  EXPECT_EQ(a.passes, 3);
  EXPECT_EQ(bounds.rows, cloud->size());
  p.bounds = nullptr;
  EXPECT_EQ(automaticTileSize(b, memory), p.tile_size);
  const TiledResult rb = computeTiledRibbons(b, p, without);
  EXPECT_EQ(b.passes, 4);
  EXPECT_GT(ra.tiles, 1u);
  ASSERT_EQ(with.rows.size(), without.rows.size());
  EXPECT_EQ(std::memcmp(with.rows.data(), without.rows.data(), with.rows.size() * sizeof(FrameRow)),
            0);
  EXPECT_EQ(with.ribbons, without.ribbons);
  EXPECT_EQ(ra.tiles, rb.tiles);
}

TEST(TiledRibbons, AutomaticTilesForRanksAreEnoughToShareOut)
{
  // One process where the cloud fits takes one tile; ranks that share the tiles ask 32 ranks^2,
  // as far as the cloud has min_tiles_points a tile: 60,000 points give 6 tiles at most.
  const auto cloud = quality_clouds::randomResampling(
    std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", 60000, 4);
  pcl::PCLPointCloud2 c2;
  pcl::toPCLPointCloud2(*cloud, c2);
  EXPECT_EQ(minTilesForRanks(1), 1u);
  EXPECT_EQ(minTilesForRanks(2), 128u);
  EXPECT_EQ(minTilesForRanks(3), 288u);
  const double plenty = 1e12;
  SourceBounds bounds;
  CloudPointSource one(c2), shared(c2), tight(c2), tight_one(c2);
  const double whole = automaticTileSize(one, plenty, bounds, minTilesForRanks(1));
  EXPECT_GE(whole, (bounds.hi - bounds.lo).maxCoeff());
  const double size = automaticTileSize(shared, plenty, bounds, minTilesForRanks(2));
  ASSERT_GT(size, 0.0);
  EXPECT_LT(size, whole);
  TiledParams p;
  p.tile_size = size;
  MemoryWriter out;
  const TiledResult r = computeTiledRibbons(shared, p, out);
  EXPECT_GE(r.tiles, 60000u / min_tiles_points);
  // Where memory asks for more tiles than the ranks do, the memory's size stands.
  const double memory = 120.0 * static_cast<double>(cloud->size()) + 40.0 * 60000;
  EXPECT_EQ(automaticTileSize(tight, memory, bounds, 2),
            automaticTileSize(tight_one, memory, bounds));
}

TEST(TiledRibbons, AutomaticTilesHoldNoMoreThanTheFastestSizeWhateverTheMemory)
{
  // 2.5M points spread evenly over a square, and memory for tiles of 2.4M: the memory alone
  // gives four tiles, the fullest of 2.38M points (125 of the 128 histogram cells a side); no
  // tile may hold more than max_automatic_tile_points. Where the whole cloud fits, one tile.
  constexpr std::size_t n = 2500000;
  pcl::PointCloud<pcl::PointXYZ> cloud;
  cloud.resize(n);
  std::uint64_t state = 12345;
  const auto uniform = [&state] {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<float>(state >> 40) / float(1 << 24);
  };
  for (pcl::PointXYZ& p : cloud) {
    p.x = uniform();
    p.y = uniform();
    p.z = 1e-3f * uniform();
  }
  pcl::PCLPointCloud2 c2;
  pcl::toPCLPointCloud2(cloud, c2);
  CloudPointSource source(c2), fits(c2);
  SourceBounds bounds;
  const double memory = 40.0 * n + 650.0 * 2.4e6;
  const double size = automaticTileSize(source, memory, bounds);
  ASSERT_GT(size, 0.0);
  std::map<std::array<std::int64_t, 2>, std::uint64_t> in_tile;
  for (const pcl::PointXYZ& p : cloud)
    ++in_tile[{ static_cast<std::int64_t>(std::floor((p.x - bounds.lo.x()) / size)),
                static_cast<std::int64_t>(std::floor((p.y - bounds.lo.y()) / size)) }];
  std::uint64_t fullest = 0;
  for (const auto& [tile, count] : in_tile)
    fullest = std::max(fullest, count);
  EXPECT_LE(fullest, max_automatic_tile_points);
  EXPECT_GT(fullest, max_automatic_tile_points / 8); // not needlessly small
  EXPECT_GE(automaticTileSize(fits, 1e12, bounds), (bounds.hi - bounds.lo).maxCoeff());
}

/** 300,000 points on bun_zipper's faces. */
pcl::PointCloud<pcl::PointXYZ>::Ptr
failingCloud()
{
  return quality_clouds::randomResampling(
    std::string(PCL_RIBBONS_TEST_DATA) + "/bun_zipper.ply", 300000, 5);
}

TEST(TiledRibbons, AReadThatFailsHalfWayLeavesNoFile)
{
  const TempDir dir;
  const auto cloud = failingCloud();
  const std::string path = dir.path("tiled_failing.ply");
  FailingSource source(*cloud);
  TiledParams p;
  p.tile_size = tile;
  RibbonPlyWriter writer(path);
  EXPECT_THROW(computeTiledRibbons(source, p, writer), RibbonFileError);
  struct stat st;
  EXPECT_NE(::stat(path.c_str(), &st), 0);
}

TEST(TiledRibbons, AWriteThatFailsHalfWayIsThrownAndLeavesNoFile)
{
  // A write the disk refuses half-way (here the file size limit, as a full disk would) is thrown
  // to the caller with its sentence, and nothing is left. 400,000 rows are 33 MB, several of the
  // writer's blocks; the limit of 10 MB stops the file in the middle.
  const TempDir dir;
  const std::string path = dir.path("cut.ply");
  std::vector<FrameRow> rows(400000);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    FrameRow& f = rows[i];
    std::memset(&f, 0, sizeof f);
    f.left = f.right = f.up = f.down = static_cast<index_t>(i);
  }
  struct rlimit before;
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &before), 0);
  const auto xfsz = std::signal(SIGXFSZ, SIG_IGN);
  struct rlimit small = before;
  small.rlim_cur = 10u << 20;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  bool thrown = false;
  try {
    RibbonPlyWriter writer(path);
    writer.begin(rows.size(), 0);
    for (std::size_t at = 0; at < rows.size(); at += 1000)
      writer.frames(rows.data() + at, 1000);
    writer.commit();
  } catch (const RibbonFileError& e) {
    thrown = true;
    EXPECT_NE(std::string(e.what()).find("cannot write " + path), std::string::npos) << e.what();
  }
  ::setrlimit(RLIMIT_FSIZE, &before);
  std::signal(SIGXFSZ, xfsz);
  EXPECT_TRUE(thrown);
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.dir()),
                          std::filesystem::directory_iterator()),
            0)
    << "a file or a temporary stayed behind";
}

TEST(TiledRibbons, ABinaryPcdCutShortIsRefusedWhenOpenedWithTheReason)
{
  const TempDir dir;
  const std::string full = dir.path("tiled_full.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(full, *failingCloud()), 0);
  ASSERT_EQ(::truncate(full.c_str(), 1000000), 0);
  try {
    FilePointSource f(full);
    ADD_FAILURE() << "a truncated file was opened";
  } catch (const RibbonFileError& e) {
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
  }
}

} // namespace

TEST(TiledRibbons, DoublesFarFromZeroAreReadRelativeToTheirFirstFinitePointRounded)
{
  // The rule: near zero nothing moves; far from it, the first finite point rounded.
  EXPECT_EQ(doubleCoordinatesOrigin(Eigen::Vector3d(999.9, -1000.0, 3.0)), Eigen::Vector3d::Zero());
  EXPECT_EQ(doubleCoordinatesOrigin(Eigen::Vector3d(0.2, -1000.6, 3.5)),
            Eigen::Vector3d(0.0, -1001.0, 4.0));
  EXPECT_EQ(doubleCoordinatesOrigin(Eigen::Vector3d(NAN, 5e6, 0.0)), Eigen::Vector3d::Zero());
}

namespace {

/** A bumpy 30 x 30 grid of floats near zero. */
pcl::PointCloud<pcl::PointXYZ>
smallGrid()
{
  pcl::PointCloud<pcl::PointXYZ> small;
  for (int j = 0; j < 30; ++j)
    for (int i = 0; i < 30; ++i)
      small.push_back(pcl::PointXYZ(0.01f * i, 0.013f * j, 0.001f * ((i * 7 + j * 3) % 5)));
  return small;
}

} // namespace

TEST(TiledRibbons, SourcesReadDoublesFarFromZeroRelativeToTheirOrigin)
{
  // A cloud of doubles 5,000 km out (the first row not finite), with a sensor beside it, as a
  // binary PCD, a compressed one, a binary PLY and a cloud in memory.
  const TempDir dir;
  const pcl::PointCloud<pcl::PointXYZ> small = smallGrid();
  const Eigen::Vector3d offset(512345.678, 5123456.789, 123.4);
  const pcl::PCLPointCloud2 c2 =
    test_clouds::doubleXyzCloud(static_cast<std::uint32_t>(small.size()), 1, [&](std::size_t i) {
      return i == 0 ? Eigen::Vector3d::Constant(NAN)
                    : Eigen::Vector3d(small[i].getVector3fMap().cast<double>() + offset);
    });
  const Eigen::Vector3d origin =
    (small[1].getVector3fMap().cast<double>() + offset).array().round();
  const Eigen::Vector3f sensor(512400.f, 5123400.f, 150.f);
  const std::string binary = dir.path("far_binary.pcd"), packed = dir.path("far_packed.pcd"),
                    ply = dir.path("far_binary.ply");
  pcl::PCDWriter writer;
  const Eigen::Vector4f sensor4(sensor.x(), sensor.y(), sensor.z(), 0.f);
  ASSERT_EQ(writer.writeBinary(binary, c2, sensor4), 0);
  ASSERT_EQ(writer.writeBinaryCompressed(packed, c2, sensor4), 0);
  ASSERT_EQ(
    pcl::io::savePLYFile(ply, c2, Eigen::Vector4f::Zero(), Eigen::Quaternionf::Identity(), true),
    0);
  std::vector<std::unique_ptr<PointSource>> sources;
  for (const std::string& path : { binary, packed, ply })
    sources.push_back(std::make_unique<FilePointSource>(path));
  sources.push_back(std::make_unique<CloudPointSource>(c2, sensor));
  for (std::size_t s = 0; s < sources.size(); ++s) {
    SCOPED_TRACE(s);
    PointSource& source = *sources[s];
    EXPECT_EQ(source.origin(), origin);
    if (s != 2) { // a PLY has no sensor
      EXPECT_TRUE(
        source.sensorOrigin().isApprox((sensor.cast<double>() - origin).cast<float>(), 1e-6f));
    }
    for (int pass = 0; pass < 2; ++pass) {
      const auto [row, bad] = readAndCountWrong(source, 100, [&](std::size_t r, int a, float got) {
        if (r == 0)
          return !std::isnan(got);
        // the float of (input - origin): within a float's step of the point
        return !(std::abs(got - static_cast<float>(small[r].data[a] + offset[a] - origin[a])) <=
                 1e-6f);
      });
      EXPECT_EQ(row, small.size());
      EXPECT_EQ(bad, 0u);
    }
  }
}

TEST(TiledRibbons, ACloudOfFloatsIsNotMovedWhateverItsPlace)
{
  pcl::PointCloud<pcl::PointXYZ> far_floats = smallGrid();
  for (auto& p : far_floats)
    p.x += 5e6f;
  pcl::PCLPointCloud2 f2;
  pcl::toPCLPointCloud2(far_floats, f2);
  EXPECT_EQ(CloudPointSource(f2).origin(), Eigen::Vector3d::Zero());
}
