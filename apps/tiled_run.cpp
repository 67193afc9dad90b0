// pcd_to_ribbons' tiled run (--tile-size, and pcd_to_ribbons_mpi): ribbons in bounded memory.
#include "pcd_to_ribbons.h"
#include "app_internal.h"
#include "tiled_picture.h"
#ifdef PCL_RIBBONS_MPI
#include "mpi_exchange.h"
#endif
#include "tiled_writers.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <vector>
#include <fstream>
#include <limits>
#include <memory>
#include <optional>
#include <sstream>

#include <sys/resource.h>
#include <unistd.h>

#include <pcl/io/pcd_io.h>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/files.h>
#include <pcl_ribbons/ribbon_io.h>

namespace ribbons_app::pcd_to_ribbons {

namespace {

/** A source whose read failures are the input's (exit 4), not an output's. */
class InputSource : public pcl_ribbons::PointSource
{
public:
  InputSource(pcl_ribbons::PointSource& s, const std::string& path)
    : s_(s)
    , path_(path)
  {
  }
  std::uint64_t rows() const override { return s_.rows(); }
  void rewind() override
  {
    guard([&] { s_.rewind(); });
    next_ = 0;
  }
  void seek(std::uint64_t row) override
  {
    guard([&] { s_.seek(row); });
    next_ = std::min(row, rows()); // as the sources clamp
  }
  std::size_t read(float* xyz, std::size_t max) override
  {
    return readWithVectors(xyz, nullptr, nullptr, max);
  }
  bool hasNormals() const override { return s_.hasNormals(); }
  bool hasDirections() const override { return s_.hasDirections(); }
  std::size_t readWithVectors(float* xyz,
                              float* normals,
                              float* directions,
                              std::size_t max) override
  {
    std::size_t n = 0;
    guard([&] { n = s_.readWithVectors(xyz, normals, directions, max); });
    refuseHugeCoordinates(xyz, n);
    next_ += n;
    rows_read_ += n;
    return n;
  }
  Eigen::Vector3f sensorOrigin() const override { return s_.sensorOrigin(); }
  Eigen::Vector3f sensorAxis() const override { return s_.sensorAxis(); }
  Eigen::Vector3d origin() const override { return s_.origin(); }

private:
  /** The one piece's refusal (loadCloud): a finite coordinate beyond max_coordinate. */
  void refuseHugeCoordinates(const float* xyz, std::size_t n) const
  {
    static const char* const axis[3] = { "x", "y", "z" };
    const Eigen::Vector3d origin = s_.origin();
    for (std::size_t i = 0; i < n; ++i)
      for (int a = 0; a < 3; ++a) {
        const double v = xyz[3 * i + a] + origin[a];
        if (std::isfinite(v) && std::abs(v) > pcl_ribbons::max_coordinate)
          throw hugeCoordinate(path_, axis[a], v, next_ + i);
      }
  }
  template<class F>
  void guard(F f)
  {
    try {
      f();
    } catch (const pcl_ribbons::RibbonFileError& e) {
      throw Failure(unreadable_input, e.what());
    }
  }
  pcl_ribbons::PointSource& s_;
  std::string path_;
  std::uint64_t next_ = 0;      ///< the row that the next read starts at
  std::uint64_t rows_read_ = 0; ///< over every pass

public:
  std::uint64_t rowsRead() const { return rows_read_; }
};

/** computeTiledRibbons, its refusals turned into the tool's exit codes. */
pcl_ribbons::TiledResult
computeTiled(pcl_ribbons::PointSource& source,
             const pcl_ribbons::TiledParams& p,
             pcl_ribbons::TiledRibbonWriter& writer,
             const std::string& input)
{
  try {
    return pcl_ribbons::computeTiledRibbons(source, p, writer);
  } catch (const pcl_ribbons::InvalidInputError& e) {
    const std::string what = e.what();
    if (what.find("no finite point") != std::string::npos)
      throw noFinitePoint(input, source.rows());
    throw Failure(usage, what); // a tile size that cuts the cloud into too many tiles
  }
}

/**
 * The input as a source of points: a binary file read where it lies, any other loaded whole into
 * `whole` first (its time in t.load). Throws Failure.
 */
std::unique_ptr<pcl_ribbons::PointSource>
openSource(const Request& q, LoadedCloud& whole, Progress& progress, Timings& t)
{
  std::unique_ptr<pcl_ribbons::PointSource> file_source;
  try {
    if (pcl_ribbons::FilePointSource::canRead(q.input))
      file_source = std::make_unique<pcl_ribbons::FilePointSource>(q.input);
    else {
      progress.stage("reading " + q.input + " (whole: not a binary file)");
      auto t0 = std::chrono::steady_clock::now();
      whole = loadCloud(q.input);
      t.load = seconds(t0);
      progress.done();
      // The source finds the same origin itself, and takes the sensor in the input's coordinates.
      file_source = std::make_unique<pcl_ribbons::CloudPointSource>(
        whole.fields,
        (whole.sensor_origin.cast<double>() + whole.origin).cast<float>(),
        whole.sensor_orientation * Eigen::Vector3f::UnitZ());
    }
  } catch (const pcl_ribbons::RibbonFileError& e) {
    throw Failure(unreadable_input, e.what());
  }
  return file_source;
}

/**
 * What the input says of its sensor (sensorFacts): the cloud loaded whole, or a binary PCD's
 * header (WIDTH, HEIGHT, VIEWPOINT); a binary PLY is one row of points seen from the origin.
 */
SensorFacts
inputSensor(const Request& q, const LoadedCloud& whole)
{
  if (!whole.fields.data.empty())
    return sensorFacts(whole);
  SensorFacts s;
  s.known = true;
  if (lowerExtension(q.input) != ".pcd")
    return s;
  pcl::PCDReader reader;
  pcl::PCLPointCloud2 header;
  Eigen::Vector4f origin;
  Eigen::Quaternionf orientation;
  int version = 0, data_type = 0;
  unsigned int data_at = 0;
  if (reader.readHeader(q.input, header, origin, orientation, version, data_type, data_at) < 0)
    return s; // checked before: does not happen
  s.width = header.width;
  s.height = header.height;
  s.position = origin.head<3>().cast<double>();
  s.orientation = orientation.cast<double>();
  return s;
}

/** The tiles of edge `tile` over the box of `b` (at least 1). */
double
tilesOver(const pcl_ribbons::SourceBounds& b, double tile)
{
  double cells = 1.0;
  for (int a = 0; a < 3; ++a)
    cells *= std::floor(std::max(0.0, b.hi[a] - b.lo[a]) / tile) + 1.0;
  return cells;
}

/**
 * Refuses (exit 2) a tile size that cuts the cloud's box into more tiles than a tile a few dozen
 * points would make: the tiles' fixed costs would then outweigh their points. The sentence gives
 * the least size that passes.
 */
void
checkTileCount(double tile, const pcl_ribbons::SourceBounds& b)
{
  constexpr double points_a_tile = 64; // the fewest points a tile is worth, on average
  const double most = std::max(64.0, double(b.usable) / points_a_tile);
  if (b.usable == 0 || tilesOver(b, tile) <= most)
    return;
  double lo = tile, hi = std::max(tile, (b.hi - b.lo).maxCoeff()) * 2.0;
  for (int i = 0; i < 60; ++i) { // bisection on the edge: the count falls as the edge grows
    const double mid = 0.5 * (lo + hi);
    (tilesOver(b, mid) <= most ? hi : lo) = mid;
  }
  throw Failure(usage,
                "--tile-size " + number(tile) + " would cut the cloud into " +
                  number(tilesOver(b, tile)) + " tiles for " + std::to_string(b.usable) +
                  " points; the least tile size for it is " + number(hi * (1.0 + 1e-5)) +
                  " (or --tile-size 0 to size them from the memory).");
}

/**
 * The tiled run's parameters: the stages' as the options ask, the directory of its temporary
 * files, and the tile size (--tile-size 0: chosen for --memory in a first pass over `source`,
 * whose bounds `bounds` keeps for the run). Throws Failure.
 */
pcl_ribbons::TiledParams
tiledParams(const Request& q,
            pcl_ribbons::PointSource& source,
            pcl_ribbons::SourceBounds& bounds,
            Progress& progress,
            Timings& t)
{
  const PipelineOptions& po = q.shared.pipeline;
  pcl_ribbons::TiledParams p;
  p.estimation = estimationParams(po, source.origin());
  p.linker.seed = po.seed;
  p.want_u = po.want_u;
  p.want_v = po.want_v;
  p.reuse_tile_pages = true; // the tool's process is the run's own
  const char* tmp = std::getenv("TMPDIR");
  p.work_dir = !q.temp_dir.empty() ? q.temp_dir : tmp && *tmp ? tmp : "/tmp";
  double tile = q.tile_size;
  if (tile == 0.0) {
    progress.stage("choosing the tile size");
    const auto t0 = std::chrono::steady_clock::now();
    const double memory = memoryBudget(q);
    const int ranks = q.exchange ? q.exchange->size() : 1;
    tile = pcl_ribbons::automaticTileSize(
      source, memory, bounds, pcl_ribbons::minTilesForRanks(ranks), q.exchange);
    p.bounds = &bounds;
    t.load += seconds(t0); // two reads of the input, one of them the tiled run's first
    if (tile == 0.0)
      throw noFinitePoint(q.input, source.rows());
    progress.done();
  }
  else {
    bounds = pcl_ribbons::sourceBounds(source, q.exchange); // the run's own first pass, made here
    p.bounds = &bounds;
    checkTileCount(tile, bounds);
  }
  p.tile_size = tile;
  p.exchange = q.exchange;
  p.tail_threads = q.tail_threads;
  p.remove_outliers = po.remove_outliers;
  p.outlier_k = po.k; // one piece's rule takes -k, with --radius too
  return p;
}

/** The ribbons' outputs: the PLY or VTP of -o, the pictures of --png and --svg; each optional. */
struct RibbonOutputs : pcl_ribbons::TiledRibbonWriter
{
  std::unique_ptr<pcl_ribbons::TiledRibbonWriter> file;
  std::unique_ptr<TiledPicture> png; ///< the PNG, the SVG or both
  /**
   * Where the pictures go (empty: not asked for). Their temporaries are made at commit, after
   * every tile: a run killed before (a rank that dies) leaves no file.
   */
  OutputFiles* files = nullptr;
  std::string png_path, svg_path;
  std::string camera_path;      ///< --save-camera (empty: not asked for)
  CameraOptions camera_options; ///< the picture's, for the camera file's coordinates
  int width = 0, height = 0;
  void begin(std::uint64_t rows, std::uint64_t ribbons) override
  {
    if (file)
      file->begin(rows, ribbons);
    if (png)
      png->begin(rows);
  }
  void frames(const pcl_ribbons::FrameRow* f, std::size_t n) override
  {
    if (file)
      file->frames(f, n);
    if (png)
      png->frames(f, n);
  }
  void ribbon(pcl_ribbons::RibbonDirection d,
              const pcl_ribbons::index_t* rib,
              std::size_t n) override
  {
    if (file)
      file->ribbon(d, rib, n);
    if (png)
      png->ribbon(d, rib, n);
  }
  void commit() override
  {
    if (file)
      file->commit();
    if (png) {
      png->finish();
      if (!png_path.empty())
        pcl_ribbons::savePNG(files->temporaryFor(png_path), png->image());
      if (!svg_path.empty())
        png->writeSvg(files->temporaryFor(svg_path));
      if (!camera_path.empty())
        pcl_ribbons::writeFileAtomically(
          files->temporaryFor(camera_path),
          cameraFileText(
            cameraFileOf(png->camera(), png->depthSpan(), camera_options, width, height)));
    }
  }
};

/**
 * The tiled run's outputs: the frames PCD of --frames from the tiles' rows, the ribbons' outputs
 * from them or, with --lod, from their level of detail.
 */
struct TiledOutputs : pcl_ribbons::TiledRibbonWriter
{
  std::unique_ptr<TiledFramesWriter> pcd;
  RibbonOutputs out;
  std::unique_ptr<TiledLevelOfDetail> lod; ///< between the tiles and `out`
  pcl_ribbons::TiledRibbonWriter& ribbons()
  {
    return lod ? static_cast<pcl_ribbons::TiledRibbonWriter&>(*lod) : out;
  }
  void begin(std::uint64_t rows, std::uint64_t ribbon_count) override
  {
    if (pcd)
      pcd->begin(rows);
    ribbons().begin(rows, ribbon_count);
  }
  void frames(const pcl_ribbons::FrameRow* f, std::size_t n) override
  {
    if (pcd)
      pcd->frames(f, n);
    ribbons().frames(f, n);
  }
  void ribbon(pcl_ribbons::RibbonDirection d,
              const pcl_ribbons::index_t* rib,
              std::size_t n) override
  {
    ribbons().ribbon(d, rib, n);
  }
  void commit() override
  {
    if (pcd)
      pcd->commit();
    ribbons().commit();
  }
};

/** The writer of a run that writes no ribbons: no -o, or a rank that does not write. */
struct Nothing : pcl_ribbons::TiledRibbonWriter
{
  void begin(std::uint64_t, std::uint64_t) override {}
  void frames(const pcl_ribbons::FrameRow*, std::size_t) override {}
  void ribbon(pcl_ribbons::RibbonDirection, const pcl_ribbons::index_t*, std::size_t) override {}
  void commit() override {}
};

/** The bytes a point of a batch of the picture takes at its peak: docs/tuning.md. */
constexpr double picture_bytes_a_point = 600.0;

/** What the picture of a tiled run is drawn with: the one piece's camera, style and sets. */
TiledPictureOptions
pictureOptions(const Request& q,
               const pcl_ribbons::PointSource& source,
               const pcl_ribbons::TiledParams& p,
               const SensorFacts& sensor)
{
  TiledPictureOptions o;
  o.camera = q.shared.cameraFor(q.distance);
  o.camera.origin = source.origin();
  o.camera.sensor = sensor;
  o.width = q.width;
  o.height = q.height;
  o.style = q.shared.style;
  o.lines = q.shared.lines;
  o.want_u = p.want_u;
  o.want_v = p.want_v;
  o.threads = q.writingThreads();
  o.work_dir = p.work_dir;
  // A quarter of the memory budget for a batch of ribbons (its graph, strokes and their render).
  o.batch_points = static_cast<std::size_t>(
    std::clamp(memoryBudget(q) / (4.0 * picture_bytes_a_point), 65536.0, 4194304.0));
  return o;
}

/**
 * computeTiled, writing the ribbons (PLY or VTP), the frames and the picture where asked for and
 * this process writes, decimated first with --lod; the picture's camera into `drawn`, the level
 * of detail's points and seconds into `m`.
 */
pcl_ribbons::TiledResult
computeAndWrite(const Request& q,
                OutputFiles& files,
                pcl_ribbons::PointSource& source,
                const pcl_ribbons::TiledParams& p,
                const SensorFacts& sensor,
                std::optional<pcl_ribbons::Camera>& drawn,
                Made& m)
{
  const int lod = q.shared.pipeline.lod;
  if ((!q.out.ribbons.empty() || !q.out.frames.empty() || !q.out.png.empty() ||
       !q.out.svg.empty() || (lod > 0 && !q.out.stats.empty())) &&
      q.writes()) {
    TiledOutputs writer;
    TiledPictureOptions picture = pictureOptions(q, source, p, sensor);
    picture.png = !q.out.png.empty();
    picture.svg = !q.out.svg.empty();
    if (picture.png || picture.svg)
      writer.out.png = std::make_unique<TiledPicture>(picture);
    writer.out.files = &files;
    if (picture.png)
      writer.out.png_path = q.out.png;
    if (picture.svg)
      writer.out.svg_path = q.out.svg;
    writer.out.camera_path = q.shared.save_camera;
    writer.out.camera_options = picture.camera;
    writer.out.width = q.width;
    writer.out.height = q.height;
    const bool vtp = endsWith(q.out.ribbons, ".vtp") || endsWith(q.out.ribbons, ".VTP");
    if (!q.out.ribbons.empty() && !vtp)
      writer.out.file = std::make_unique<TiledPlyWriter>(files, q.out.ribbons, source.origin());
    else if (!q.out.ribbons.empty())
      writer.out.file =
        std::make_unique<TiledVtpWriter>(files, q.out.ribbons, source.origin(), p.work_dir);
    if (!q.out.frames.empty()) {
      const Eigen::Vector3f viewpoint =
        (source.sensorOrigin().cast<double>() + source.origin()).cast<float>();
      writer.pcd =
        std::make_unique<TiledFramesWriter>(files, q.out.frames, source.origin(), viewpoint);
    }
    if (lod > 0) // a batch of ribbons as large as the picture's
      writer.lod = std::make_unique<TiledLevelOfDetail>(
        lod, q.writingThreads(), p.work_dir, picture.batch_points, writer.out);
    const pcl_ribbons::TiledResult r = computeTiled(source, p, writer, q.input);
    if (writer.out.png) {
      drawn = writer.out.png->camera();
      m.camera = writer.out.png->cameraChoice();
      m.contours = writer.out.png->contours();
      m.t.rendering = writer.out.png->seconds();
    }
    if (writer.lod) {
      m.lod_points = writer.lod->coarsePoints();
      m.t.decimation = writer.lod->seconds();
      // One piece's figures after --lod are the coarse ribbons', on clouds of their own.
      m.figures.has_u = p.want_u;
      m.figures.has_v = p.want_v;
      if (p.want_u)
        m.figures.u = writer.lod->statistics(pcl_ribbons::RibbonDirection::u);
      if (p.want_v)
        m.figures.v = writer.lod->statistics(pcl_ribbons::RibbonDirection::v);
    }
    return r;
  }
  Nothing nothing;
  return computeTiled(source, p, nothing, q.input);
}

/** The tiled run's timings, counts, cautions and figures, into what the run made. */
void
takeResult(const pcl_ribbons::TiledResult& r, const Eigen::Vector3d& origin, Made& m)
{
  Timings& t = m.t;
  t.load += r.seconds_binning;
  t.estimation = r.seconds_estimation;
  t.linking = r.seconds_linking;
  // The level of detail and the picture run as the ribbons come.
  t.writing = r.seconds_writing - t.decimation - t.rendering;
  m.points = r.rows;
  m.origin = origin;
  m.valid = r.valid;
  m.duplicates = r.duplicates;
  m.outliers = r.outliers;
  m.cautions = r.estimation;
  m.threads_used = r.estimation.threads_used;
  if (m.lod_points > 0)
    return; // the figures are the level of detail's (computeAndWrite)
  RibbonFigures& f = m.figures;
  f.has_u = r.has_u;
  f.has_v = r.has_v;
  f.u = r.u;
  f.v = r.v;
  f.crossing = r.has_u && r.has_v;
  f.uv_abs_cos = r.uv_abs_cos;
}

/**
 * The one piece's refusal of a radius that would give more than max_radius_neighbours a point
 * (checkRadius in pipeline.cpp), counted around the same 16 spread rows in two passes.
 */
void
checkRadius(pcl_ribbons::PointSource& source, double radius)
{
  const std::uint64_t n = source.rows();
  std::vector<Eigen::Vector3f> q;
  std::vector<std::uint64_t> at;
  for (std::uint64_t s = 0; s < 16 && n > 0; ++s)
    at.push_back((s * 2 + 1) * n / 32);
  std::vector<float> xyz(3 * 4096);
  source.rewind();
  std::uint64_t row = 0;
  for (std::size_t got; (got = source.read(xyz.data(), 4096)) > 0; row += got)
    for (const std::uint64_t a : at)
      if (a >= row && a < row + got) {
        const Eigen::Vector3f p(xyz[3 * (a - row)], xyz[3 * (a - row) + 1], xyz[3 * (a - row) + 2]);
        if (p.allFinite())
          q.push_back(p);
      }
  const float r2 = static_cast<float>(radius * radius);
  std::uint64_t within = 0;
  source.rewind();
  for (std::size_t got; (got = source.read(xyz.data(), 4096)) > 0;)
    for (std::size_t i = 0; i < got; ++i) {
      const Eigen::Vector3f p(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
      for (const Eigen::Vector3f& c : q)
        within += (p - c).squaredNorm() <= r2;
    }
  const std::uint64_t mean = q.empty() ? 0 : within / q.size();
  if (mean > max_radius_neighbours)
    throw tooManyRadiusNeighbours(radius, mean);
}

/**
 * Every rank's report on rank 0 (pcd_to_ribbons_mpi: collective, every rank calls it); empty in
 * one process and on the other ranks.
 */
std::vector<RankReport>
rankReports(const Request& q,
            double bytes_read,
            const pcl_ribbons::TiledResult& r,
            double run_seconds)
{
#ifdef PCL_RIBBONS_MPI
  if (const auto* mpi = dynamic_cast<const MpiExchange*>(q.exchange))
    return mpi->gather({ bytes_read,
                         double(mpi->bytesSent()),
                         mpi->exchangeSeconds(),
                         run_seconds,
                         r.seconds_binning,
                         r.seconds_estimation,
                         r.seconds_linking,
                         r.seconds_writing,
                         double(mpi->exchanges()) });
#else
  (void)q;
  (void)bytes_read;
  (void)r;
  (void)run_seconds;
#endif
  return {};
}

/**
 * The stats' "mpi": per rank what it read and sent, its share of the run in the exchange (idle:
 * waiting for the other ranks, or sending) and its stages' seconds, exchanges included; and the
 * threads rank 0 took once the others were done.
 */
nlohmann::ordered_json
mpiJson(const std::vector<RankReport>& ranks, std::uint64_t points, int writing_threads)
{
  nlohmann::ordered_json per_rank = nlohmann::ordered_json::array();
  for (std::size_t r = 0; r < ranks.size(); ++r) {
    const RankReport& k = ranks[r];
    per_rank.push_back({ { "rank", r },
                         { "bytes_read", k.bytes_read },
                         { "bytes_sent", k.bytes_sent },
                         { "bytes_sent_a_point", points ? k.bytes_sent / double(points) : 0.0 },
                         { "seconds", k.seconds },
                         { "exchange_share", k.seconds > 0 ? k.exchange_seconds / k.seconds : 0.0 },
                         { "exchanges", k.exchanges },
                         { "timings_s",
                           { { "binning", k.binning_seconds },
                             { "tiles", k.tiles_seconds },
                             { "linking", k.linking_seconds },
                             { "writing", k.writing_seconds } } } });
  }
  return { { "ranks", ranks.size() },
           { "writing_threads", writing_threads },
           { "per_rank", per_rank } };
}

/** The largest side of the box of `source`'s finite points (0 for none): one more pass. */
double
extentOf(pcl_ribbons::PointSource& source)
{
  source.rewind();
  Eigen::Array3d lo = Eigen::Array3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Array3d hi = -lo;
  std::vector<float> xyz(3 * 4096);
  for (std::size_t n; (n = source.read(xyz.data(), 4096)) > 0;)
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Array3d p(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
      if (p.isFinite().all()) {
        lo = lo.min(p);
        hi = hi.max(p);
      }
    }
  return (hi >= lo).all() ? (hi - lo).maxCoeff() : 0.0;
}

} // namespace

Made
runTiled(const Request& q, OutputFiles& files)
{
  const auto t_start = std::chrono::steady_clock::now();
  Made m;
  Progress progress(q.quiet, q.verbose);
  const PipelineOptions& po = q.shared.pipeline;
  const HeaderFacts facts = checkInput(q.input);
  checkTiledMemory(facts.points);
  const double floor_bytes = tiledFloorBytes(facts.points);
  if (q.memory_gb > 0 && floor_bytes > q.memory_gb * 1e9 && q.writes() && !q.quiet)
    std::printf("%llu points in tiles need about %.2f GB whatever the tile size (the whole "
                "cloud's arrays while the ribbons are linked), more than --memory %.2f GB: the "
                "tiles are sized for --memory, the linking takes more.\n",
                static_cast<unsigned long long>(facts.points),
                floor_bytes / 1e9,
                q.memory_gb);
  std::unique_ptr<pcl_ribbons::PointSource> file_source;
  LoadedCloud whole; // ASCII files are loaded whole
  file_source = openSource(q, whole, progress, m.t);
  InputSource source(*file_source, q.input);
  if (po.field == "input" && !source.hasDirections())
    throw noDirectionField(q.input);
  if (po.radius > 0.0 && q.writes()) // rank 0's refusal stops every rank (MPI_Abort)
    checkRadius(source, po.radius);
  pcl_ribbons::SourceBounds bounds; // the automatic size's first pass, the tiled run's too
  pcl_ribbons::TiledParams p = tiledParams(q, source, bounds, progress, m.t);
  const double tile = p.tile_size;
  std::string shown;
  p.progress = [&](const std::string& stage, double) {
    if (stage == shown)
      return;
    if (!shown.empty())
      progress.done();
    shown = stage;
    progress.stage(stage);
  };
  std::optional<pcl_ribbons::Camera> drawn; // the picture's camera, for the stats
  const pcl_ribbons::TiledResult r =
    computeAndWrite(q, files, source, p, inputSensor(q, whole), drawn, m);
  if (!shown.empty())
    progress.done();
  const std::vector<RankReport> ranks =
    rankReports(q, double(source.rowsRead()) * double(facts.point_bytes), r, seconds(t_start));
  if (!q.writes())
    return m; // rank 0 writes and reports
  if (r.valid == 0)
    throw noFrameFailure(extentOf(source), po.k, po.radius);
  takeResult(r, source.origin(), m);
  progress.detail(std::to_string(r.tiles) + " tiles of " + std::to_string(tile) + ", " +
                  std::to_string(r.halo_points) + " halo points, " +
                  std::to_string(r.cross_tile_links) + " links across tiles");
  const auto t0 = std::chrono::steady_clock::now();
  if (!q.out.stats.empty()) {
    nlohmann::ordered_json params = parametersJson(q);
    params["tile_size"] = tile;
    params["automatic_tiles"] = q.automatic_tiles;
    nlohmann::ordered_json j = statsHead(q, m, std::move(params));
    j["tiles"] = { { "tiles", r.tiles },
                   { "halo_points", r.halo_points },
                   { "halo_widenings", r.halo_widenings },
                   { "claimed_links", r.claimed_links },
                   { "cross_tile_links", r.cross_tile_links },
                   { "inexact_points", r.inexact_points },
                   { "links_to_strays", r.links_to_strays } };
    if (drawn)
      j["camera"] = cameraJson(*drawn, source.origin(), q, m);
    if (!ranks.empty())
      j["mpi"] = mpiJson(
        ranks, r.points, static_cast<int>(pcl_ribbons::resolveThreadCount(q.writingThreads())));
    j["timings_s"] = timingsJson(m.t, seconds(t0), seconds(t_start));
    pcl_ribbons::writeFileAtomically(files.temporaryFor(q.out.stats), j.dump(2) + "\n");
  }
  m.written = files.commit();
  m.total = seconds(t_start);
  return m;
}

double
memoryBudget(const Request& q)
{
  // Half of the memory there is (and of the address-space limit).
  return q.memory_gb > 0 ? q.memory_gb * 1e9 : static_cast<double>(0.5L * availableMemory(1.0L));
}

void
tileWhereNeeded(Request& q)
{
  const PipelineOptions& po = q.shared.pipeline;
  // The tiles' memory model (automaticTileSize's bytes a tile point) holds for neighbourhoods up
  // to this size; beyond it a run stays in one piece and meets checkMemory.
  constexpr int modelled_neighbours = 64;
  if (q.tile_size >= 0.0 || q.ribbons_input || po.radius > 0.0 ||
      std::max(po.k, po.wide_k) > modelled_neighbours)
    return;
  const HeaderFacts facts = checkInput(q.input);
  current_points = facts.points;
  const double need = onePieceBytes(facts.points, facts.point_bytes, po);
  const double budget = memoryBudget(q);
  if (!(need > budget))
    return;
  q.tile_size = 0.0;
  q.automatic_tiles = true;
  if (!q.quiet)
    std::printf("%llu points need about %.2f GB in one piece, more than the %.2f GB %s: making "
                "the ribbons in tiles (--tile-size 0).\n",
                static_cast<unsigned long long>(facts.points),
                need / 1e9,
                budget / 1e9,
                q.memory_gb > 0 ? "--memory allows" : "at hand (half the memory available)");
}

} // namespace ribbons_app::pcd_to_ribbons
