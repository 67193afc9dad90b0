/**
 * \file tiled_ribbons.h
 * \brief Ribbons of clouds larger than memory: the cloud cut into cubic tiles, each estimated
 * with a halo of its neighbours' points, ribbons linked over the whole cloud, written as they
 * come (docs/design.md, "Tiles").
 *
 * \code
 * pcl_ribbons::FilePointSource in("scan.pcd");            // or your own PointSource
 * pcl_ribbons::RibbonPlyWriter out("ribbons.ply");         // or your own TiledRibbonWriter
 * pcl_ribbons::TiledParams p;
 * p.tile_size = 2.0;                                       // in the cloud's units
 * const pcl_ribbons::TiledResult r = pcl_ribbons::computeTiledRibbons(in, p, out);
 * \endcode
 */
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <pcl/PCLPointCloud2.h>

#include <pcl_ribbons/estimation_params.h>
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/ribbon_statistics.h>
#include <pcl_ribbons/types.h>

namespace pcl_ribbons {

/**
 * \brief Where the points come from: read in passes (the bounds, the bins; the tile size's and
 * the outliers' where asked for), a block at a time, from the start (rewind) or, where processes
 * share the tiles (TileExchange), each from its own first row (seek).
 */
class PCL_RIBBONS_EXPORT PointSource
{
public:
  virtual ~PointSource();
  /** \brief Rows of the cloud (points, finite or not). */
  virtual std::uint64_t rows() const = 0;
  /** \brief Back to the first row. */
  virtual void rewind() = 0;
  /**
   * \brief To row `row` (at most rows()): the next read starts there. By default rewind() and
   * the rows before `row` read and dropped; FilePointSource and CloudPointSource go straight
   * there (a compressed PCD from the copy it decoded when opened).
   */
  virtual void seek(std::uint64_t row);
  /**
   * \brief The next rows, at most `max`, as x y z floats one row after another; 0 at the end.
   * Throws RibbonFileError (errors.h) where the input cannot be read.
   */
  virtual std::size_t read(float* xyz, std::size_t max) = 0;
  /** \brief Whether the rows carry normals (normal_x, normal_y, normal_z). */
  virtual bool hasNormals() const { return false; }
  /** \brief Whether the rows carry directions (dir_x, dir_y, dir_z), for DirectionField::input. */
  virtual bool hasDirections() const { return false; }
  /**
   * \brief read(xyz, max), and the same rows' normals and directions, three floats a row, into
   * `normals` and `directions` where they are not null (NaN where the source has none).
   */
  virtual std::size_t readWithVectors(float* xyz,
                                      float* normals,
                                      float* directions,
                                      std::size_t max);
  /**
   * \brief The sensor's position (a PCD's VIEWPOINT), for Orientation::sensor_origin; relative
   * to origin(), as the rows are.
   */
  virtual Eigen::Vector3f sensorOrigin() const { return Eigen::Vector3f::Zero(); }
  /**
   * \brief The sensor's viewing axis (its +z turned by a PCD's VIEWPOINT orientation), along which
   * depth steps are looked for (EstimationParams::mend_depth_steps); a unit vector.
   */
  virtual Eigen::Vector3f sensorAxis() const { return Eigen::Vector3f::UnitZ(); }
  /**
   * \brief What read() subtracts from every point: doubleCoordinatesOrigin (ribbon_io.h) for x, y,
   * z stored as double, zero otherwise. The input's own coordinates are a row's plus this.
   */
  virtual Eigen::Vector3d origin() const { return Eigen::Vector3d::Zero(); }
};

/**
 * \brief A binary .pcd or binary little-endian .ply file (vertices first, no lists among their
 * properties) as a PointSource, read a block at a time. Throws RibbonFileError where the file is
 * of another kind (load those with PCL and pass a CloudPointSource), cannot be read, is
 * truncated or has no x, y, z.
 */
class PCL_RIBBONS_EXPORT FilePointSource : public PointSource
{
public:
  explicit FilePointSource(const std::string& path);
  ~FilePointSource() override;
  /** \brief Whether `path` is a file of a kind FilePointSource reads (its header says so). */
  static bool canRead(const std::string& path);
  std::uint64_t rows() const override;
  void rewind() override;
  void seek(std::uint64_t row) override;
  std::size_t read(float* xyz, std::size_t max) override;
  bool hasNormals() const override;
  bool hasDirections() const override;
  std::size_t readWithVectors(float* xyz,
                              float* normals,
                              float* directions,
                              std::size_t max) override;
  Eigen::Vector3f sensorOrigin() const override;
  Eigen::Vector3f sensorAxis() const override;
  Eigen::Vector3d origin() const override;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/** \brief A cloud in memory (kept by reference: it must outlive the source) as a PointSource. */
class PCL_RIBBONS_EXPORT CloudPointSource : public PointSource
{
public:
  CloudPointSource(const pcl::PCLPointCloud2& cloud,
                   Eigen::Vector3f sensor_origin = Eigen::Vector3f::Zero(),
                   Eigen::Vector3f sensor_axis = Eigen::Vector3f::UnitZ());
  std::uint64_t rows() const override;
  void rewind() override { next_ = 0; }
  void seek(std::uint64_t row) override { next_ = std::min(row, rows()); }
  std::size_t read(float* xyz, std::size_t max) override;
  bool hasNormals() const override { return vectors_[0]; }
  bool hasDirections() const override { return vectors_[1]; }
  std::size_t readWithVectors(float* xyz,
                              float* normals,
                              float* directions,
                              std::size_t max) override;
  Eigen::Vector3f sensorOrigin() const override { return sensor_; }
  Eigen::Vector3f sensorAxis() const override { return axis_; }
  Eigen::Vector3d origin() const override { return origin_; }

private:
  const pcl::PCLPointCloud2& cloud_;
  Eigen::Vector3f sensor_;
  Eigen::Vector3f axis_;
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  /** x, y, z, then normal_x, normal_y, normal_z and dir_x, dir_y, dir_z where the cloud has them. */
  std::size_t offset_[9] = {};
  std::uint8_t type_[9] = {};
  bool vectors_[2] = { false, false }; ///< normals, directions
  std::uint64_t next_ = 0;
};

/**
 * \brief One row of the result, as a RibbonFrame holds it (ribbon_frame.h): position, normal
 * (alpha3), u (alpha1), v (alpha2), H_p, surface variation, links as rows (a row's own where
 * none; NaN frame where invalid).
 */
struct FrameRow
{
  float x, y, z;
  float normal[3], u[3], v[3];
  float scale, curvature;
  index_t left, right, up, down;
  std::uint8_t valid, oriented;
  /**
   * 1 where the row repeats an earlier row's point: it takes that row's frame and links and is in
   * no ribbon (RibbonGraph's rows without a node of their own). Not a vertex property of the PLY.
   */
  std::uint8_t repeats;
};

/** \brief Where the result goes, in this order: begin, every row in order, every ribbon, commit.
 */
class PCL_RIBBONS_EXPORT TiledRibbonWriter
{
public:
  virtual ~TiledRibbonWriter();
  virtual void begin(std::uint64_t rows, std::uint64_t ribbons) = 0;
  /** \brief The next `count` rows (all rows come, in row order, over several calls). */
  virtual void frames(const FrameRow* rows, std::size_t count) = 0;
  /** \brief One ribbon, its points as rows. */
  virtual void ribbon(RibbonDirection direction, const index_t* rows, std::size_t count) = 0;
  virtual void commit() = 0;
};

/**
 * \brief Writes what computeTiledRibbons makes as a ribbon PLY (ribbon_io.h's layout, read back by
 * loadRibbonsPLY), in large blocks, whole or not at all. Throws RibbonFileError.
 */
class PCL_RIBBONS_EXPORT RibbonPlyWriter : public TiledRibbonWriter
{
public:
  explicit RibbonPlyWriter(const std::string& path);
  /** \brief With the origin the rows' coordinates are relative to (PointSource::origin()). */
  RibbonPlyWriter(const std::string& path, const Eigen::Vector3d& origin);
  ~RibbonPlyWriter() override;
  void begin(std::uint64_t rows, std::uint64_t ribbons) override;
  void frames(const FrameRow* rows, std::size_t count) override;
  void ribbon(RibbonDirection direction, const index_t* rows, std::size_t count) override;
  void commit() override;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/**
 * \brief How several processes share the tiles of each round (pcd_to_ribbons_mpi implements it
 * over MPI): each process reads its own share of the rows (rowsOfRank), sends its points of each
 * tile to all, does its share of the round's tiles, and allGather gives every process what all
 * did. With both sets asked for and two processes or more, rank 1 links the v-ribbons
 * while rank 0 links the u-ribbons, and sends them to rank 0 (gatherOnFirst); rank 0 writes. The
 * result is the same bytes as in one process.
 */
class PCL_RIBBONS_EXPORT TileExchange
{
public:
  virtual ~TileExchange();
  virtual int rank() const = 0;
  virtual int size() const = 0;
  /** \brief Every process's `mine`, concatenated in rank order (collective: all call it). */
  virtual std::vector<char> allGather(const std::vector<char>& mine) = 0;
  /**
   * \brief Every process's `mine`, concatenated in rank order, on rank 0; empty on the others
   * (collective). By default through allGather; an override need not give the others a copy.
   */
  virtual std::vector<char> gatherOnFirst(const std::vector<char>& mine);
};

/** \brief What one pass over a source finds: its rows, and the count and box of its usable points.
 */
struct SourceBounds
{
  std::uint64_t rows = 0, usable = 0;
  Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Zero();
};

/** \brief Rows [first, first + count) of a source. */
struct RowRange
{
  std::uint64_t first = 0, count = 0;
};

/**
 * \brief The rows that process `rank` of `ranks` reads of a source of `rows` rows: the rank-th of
 * `ranks` consecutive ranges as equal as can be, so that the ranks' rows in rank order are the
 * source's in row order.
 */
PCL_RIBBONS_EXPORT RowRange rowsOfRank(std::uint64_t rows, int rank, int ranks);

/** \brief Parameters of computeTiledRibbons. */
struct TiledParams
{
  /** Edge of the cubic tiles, in the cloud's units (> 0; see automaticTileSize). */
  double tile_size = 0.0;
  /**
   * The stages' parameters, as RibbonEstimation's (docs/design.md, "Stages"): every tile runs the
   * same stage list. Orientation::sensor_origin turns normals towards the source's sensorOrigin.
   * Strays are judged within each tile against the cloud's median H_p, depth steps found on
   * samples of the whole cloud (docs/design.md, "Tiles"). Given normals are taken where
   * use_input_normals is set and the source hasNormals(); DirectionField::input needs a source
   * that hasDirections(). A radius search (k 0) loads halos three radii wide.
   */
  EstimationParams estimation;
  LinkerParams linker;
  bool want_u = true, want_v = true;
  /** Directory of the temporary files (the binned points, the rows waiting to be written). */
  std::string work_dir = "/tmp";
  /** Null: every tile in this process. Else the tiles are shared (TileExchange). */
  TileExchange* exchange = nullptr;
  /**
   * Threads for what the writing process does once the others are done (with an exchange: after
   * the tiles, or after the v-ribbons came where rank 1 links them): the linking where it is
   * this process's alone, the crossing, the rows and the writer's calls. 0: the estimation's.
   * pcd_to_ribbons_mpi gives rank 0 the threads of the ranks on its machine, idle by then
   * (docs/design.md, "MPI"). The result is the same for any count.
   */
  int tail_threads = 0;
  /** Called now and then with a stage's name and how far it is (0..1). */
  std::function<void(const std::string& stage, double done)> progress;
  /**
   * The source's bounds from a pass already made (automaticTileSize's): computeTiledRibbons then
   * skips its own first pass (one read of a cloud larger than memory fewer). Null: it reads them.
   * With `exchange`, the whole source's (sourceBounds and automaticTileSize given the exchange).
   */
  const SourceBounds* bounds = nullptr;
  /**
   * Above 0 (the tool's --remove-outliers): before the frames, the points whose mean distance to
   * their `outlier_k` nearest (themselves not counted) exceeds the whole cloud's mean of those by
   * more than this many standard deviations are taken out, as statisticalOutliers (outliers.h)
   * does in one piece (the limit summed tile by tile, so equal to one piece's up to a rounding):
   * their rows get no frame and they are no point's neighbour. A pass of its own over the tiles
   * finds them (docs/design.md, "Tiles").
   */
  double remove_outliers = 0.0;
  int outlier_k = 0; ///< the rule's k (0: estimation.k)
  /**
   * While the tiles run, keep large blocks in the heap from tile to tile (glibc's malloc: no
   * mmap for them, no trimming; trimmed after the tiles), so that a tile's buffers reuse the
   * pages the tile before freed instead of fresh pages to fault in and zero (docs/design.md,
   * "A tile's pages"). It changes malloc's settings for the whole process while the tiles run,
   * and leaves glibc's dynamic mmap threshold fixed after; hence off unless asked for (the
   * tools ask). The result is the same either way.
   */
  bool reuse_tile_pages = false;
};

/** \brief What computeTiledRibbons did. */
struct TiledResult
{
  std::uint64_t rows = 0, points = 0, valid = 0;
  /** Rows that repeat an earlier row's point: one point each, with its frame (RibbonGraph). */
  std::uint64_t duplicates = 0;
  std::size_t tiles = 0;         ///< tiles holding points
  std::uint64_t halo_points = 0; ///< points loaded as halos, over all tiles
  /** Times a tile's halo had to be widened (and its neighbours searched again). */
  std::size_t halo_widenings = 0;
  /** Links between points of different tiles (each direction of each link counted). */
  std::uint64_t cross_tile_links = 0;
  /** Points of tiles done before whose free link slot a later tile's point took (mutually). */
  std::uint64_t claimed_links = 0;
  /**
   * Points whose neighbours were not certain to be exact: a tile's, where more than a few were
   * beyond a halo of twice its edge (a few are searched on their own in the whole cloud).
   */
  std::uint64_t inexact_points = 0;
  /**
   * Links taken out at the end as they named a point without a frame: a halo point framed by one
   * tile and found a stray by its own (or the other way round).
   */
  std::uint64_t links_to_strays = 0;
  /** Rows TiledParams::remove_outliers took out (a point's later rows with it). */
  std::uint64_t outliers = 0;
  /**
   * The stages' report over every tile's core: strays, linear neighbourhoods and mended depth
   * steps summed, two layers over every tile's samples, the depth steps' share from about 16,384
   * points spread over the cloud, the float step of the whole cloud.
   */
  EstimationReport estimation;
  bool has_u = false, has_v = false;
  RibbonStatistics u, v;
  double uv_abs_cos = 0.0;
  double seconds_binning = 0, seconds_estimation = 0, seconds_linking = 0, seconds_writing = 0;
};

/**
 * \brief Frames, links and ribbons of the cloud `source`, tile by tile, in memory bounded by the
 * largest tile (and a few arrays of the whole cloud for the linking; docs/tuning.md).
 *
 * Each tile's points are estimated with every point within a halo around the tile, wide enough
 * that each of the tile's own points has the same k nearest as in one piece (widened per tile
 * until it does): its frames are the one piece's. Tiles are done in rounds (breadth first over
 * touching tiles, then the parity of their grid coordinates), so that of two touching tiles one
 * is always done first and the other starts Alg. 1 from its frames and keeps its mutual links:
 * frames continue across borders and links to points of other tiles are kept, so ribbons run
 * through borders. The result depends on the cloud, the parameters and the tile size, never on
 * `threads` (nor, with `exchange`, on the number of processes).
 * Throws InvalidInputError for bad parameters or a cloud without a finite point, RibbonFileError
 * for files.
 */
PCL_RIBBONS_EXPORT TiledResult computeTiledRibbons(PointSource& source,
                                                   const TiledParams& params,
                                                   TiledRibbonWriter& writer);

/**
 * \brief A tile size for `source` such that the tiles fit `memory_bytes`: a tile holding the whole
 * cloud where that fits, else the largest edge, in steps of 1/128 of the bounds' largest side,
 * whose fullest tile holds at most (memory_bytes - 40 bytes a point) / 650 bytes of points and at
 * most max_automatic_tile_points (docs/design.md, "Tiles"). Reads the source twice; 0 for a cloud
 * without a finite point. The linking after the tiles needs a few arrays of the whole cloud
 * whatever the tile size.
 */
PCL_RIBBONS_EXPORT double automaticTileSize(PointSource& source, double memory_bytes);

/**
 * \brief One pass over `source`: its rows, usable points and their box (for TiledParams::bounds).
 * With `exchange`, each process reads its rows (rowsOfRank) and all get the whole source's
 * (collective: all call it).
 */
PCL_RIBBONS_EXPORT SourceBounds sourceBounds(PointSource& source, TileExchange* exchange = nullptr);

/** \brief The same, with the bounds its first pass found (for TiledParams::bounds). */
PCL_RIBBONS_EXPORT double automaticTileSize(PointSource& source,
                                            double memory_bytes,
                                            SourceBounds& bounds);

/**
 * \brief The same, with at least `min_tiles` non-empty tiles where the cloud has points enough
 * (min_tiles_points a tile on average; fewer tiles otherwise). For processes that share the tiles
 * (TileExchange): a round's tiles are shared out whole, so a round of one or two tiles leaves
 * every process but one waiting; minTilesForRanks gives the count. Tiles of another size give
 * other ribbons, so the same bytes as one process need the same tile size. With `exchange`, each
 * process reads its own rows (rowsOfRank) and all get the same size and whole bounds
 * (collective).
 */
PCL_RIBBONS_EXPORT double automaticTileSize(PointSource& source,
                                            double memory_bytes,
                                            SourceBounds& bounds,
                                            std::size_t min_tiles,
                                            TileExchange* exchange = nullptr);

/** \brief Below this many points a tile on average, automaticTileSize makes no more tiles. */
constexpr std::uint64_t min_tiles_points = 10000;

/**
 * \brief Where the cloud does not fit in one tile, automaticTileSize's fullest tile holds at most
 * this many points, whatever the memory allows: larger tiles made the run slower, not faster (a
 * larger tile's buffers are more fresh pages to fault in); chosen as measured: docs/tuning.md.
 */
constexpr std::uint64_t max_automatic_tile_points = 2000000;

/**
 * \brief The tiles automaticTileSize should make at least for `ranks` processes sharing them:
 * 32 ranks^2 (1 for one process), so that each round holds several tiles a rank, at most 16384
 * (a quarter of the tiles a run may have); chosen as measured: docs/tuning.md.
 */
PCL_RIBBONS_EXPORT std::size_t minTilesForRanks(int ranks);

} // namespace pcl_ribbons
