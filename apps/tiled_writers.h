// Writers of a tiled run's results beside the picture (tiled_picture.h): the ribbons as a .ply or
// a .vtp, the frames of --frames, and the level of detail (--lod) between the tiles and the
// writers (docs/design.md, "Tiles"). Each keeps in memory a block or a batch of ribbons at most,
// the rest in scratch files of the run's --temp-dir.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/files.h>
#include <pcl_ribbons/ribbon_statistics.h>
#include <pcl_ribbons/tiled_ribbons.h>

#include "output_files.h"

namespace ribbons_app {

/**
 * The ribbons PLY of -o (RibbonPlyWriter). The temporary is made when the rows come, after every
 * tile: a run stopped before (a rank that dies and takes the others with it) leaves no file.
 */
class TiledPlyWriter : public pcl_ribbons::TiledRibbonWriter
{
public:
  TiledPlyWriter(OutputFiles& files, const std::string& path, const Eigen::Vector3d& origin);
  ~TiledPlyWriter() override;
  void begin(std::uint64_t rows, std::uint64_t ribbons) override;
  void frames(const pcl_ribbons::FrameRow* rows, std::size_t count) override;
  void ribbon(pcl_ribbons::RibbonDirection direction,
              const pcl_ribbons::index_t* rows,
              std::size_t count) override;
  void commit() override;

private:
  OutputFiles& files_;
  std::string path_;
  Eigen::Vector3d origin_;
  std::unique_ptr<pcl_ribbons::RibbonPlyWriter> w_;
};

/**
 * --frames of a tiled run: every row's frame as a binary PCD of x, y, z and the RibbonFrame
 * fields (a tiled run reads positions only, so the input's other fields are not in it; k1, k2
 * NaN). Coordinates relative to an origin are written back as doubles with it added. Made, like
 * the PLY, when the rows come.
 */
class TiledFramesWriter
{
public:
  TiledFramesWriter(OutputFiles& files,
                    const std::string& path,
                    const Eigen::Vector3d& origin,
                    const Eigen::Vector3f& viewpoint);
  ~TiledFramesWriter();
  void begin(std::uint64_t rows);
  void frames(const pcl_ribbons::FrameRow* rows, std::size_t count);
  void commit();

private:
  OutputFiles& files_;
  std::string path_;
  Eigen::Vector3d origin_;
  Eigen::Vector3f viewpoint_;
  std::unique_ptr<pcl_ribbons::AtomicFile> file_;
  std::vector<char> block_;
};

/**
 * -o ribbons.vtp of a tiled run: saveRibbonsVTP's polydata (points, Normals, u, v, scale; lines
 * with direction, ribbon_id and length; the origin as field data) written as the rows come. The
 * points are the rows with a point of their own (finite, not repeating an earlier row's), in row
 * order. The arrays wait in scratch files of `work_dir` and are put together, raw, into the
 * output's temporary at commit. Throws RibbonFileError.
 */
class TiledVtpWriter : public pcl_ribbons::TiledRibbonWriter
{
public:
  TiledVtpWriter(OutputFiles& files,
                 const std::string& path,
                 const Eigen::Vector3d& origin,
                 const std::string& work_dir);
  ~TiledVtpWriter() override;
  void begin(std::uint64_t rows, std::uint64_t ribbons) override;
  void frames(const pcl_ribbons::FrameRow* rows, std::size_t count) override;
  void ribbon(pcl_ribbons::RibbonDirection direction,
              const pcl_ribbons::index_t* rows,
              std::size_t count) override;
  void commit() override;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/**
 * --lod of a tiled run (§5.3): takes the linked result as a writer does, reverses each ribbon's
 * subdivision `levels` times (decimateOnce on a batch of ribbons at a time, each ribbon on its own
 * points' frames, read from a scratch file of the rows) and gives `out` what one piece's decimate
 * makes: the coarse points of the u-ribbons then the v-ribbons, in ribbon order, each a row
 * linked along its ribbon, and the coarse ribbons. `out` gets everything at commit.
 */
class TiledLevelOfDetail : public pcl_ribbons::TiledRibbonWriter
{
public:
  TiledLevelOfDetail(int levels,
                     pcl_ribbons::thread_count threads,
                     const std::string& work_dir,
                     std::size_t batch_points,
                     pcl_ribbons::TiledRibbonWriter& out);
  ~TiledLevelOfDetail() override;
  void begin(std::uint64_t rows, std::uint64_t ribbons) override;
  void frames(const pcl_ribbons::FrameRow* rows, std::size_t count) override;
  void ribbon(pcl_ribbons::RibbonDirection direction,
              const pcl_ribbons::index_t* rows,
              std::size_t count) override;
  void commit() override;
  /** The coarse points written (known at commit). */
  std::uint64_t coarsePoints() const;
  /** Seconds spent decimating (the batches' reverse subdivision). */
  double seconds() const;
  /**
   * computeRibbonStatistics of the coarse ribbons of one set, as one piece's figures after --lod
   * (the same sums in the same order; the steps over H_p are kept, 4 bytes a coarse step).
   */
  pcl_ribbons::RibbonStatistics statistics(pcl_ribbons::RibbonDirection direction) const;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

} // namespace ribbons_app
