// What the parts of pcd_to_ribbons share: the request, what a run made, and the run's steps.
#pragma once

#include <chrono>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include <pcl_ribbons/tiled_ribbons.h>

#include "app_common.h"
#include "output_files.h"

namespace ribbons_app::pcd_to_ribbons {

/** The output paths the command line names ("" where not asked for). */
struct Outputs
{
  std::string ribbons, frames, png, svg, stats;
};

/** What the command line asks for. */
struct Request
{
  std::string input;
  SharedOptions shared;
  std::string ribbons = "both";
  float distance = 0.f;
  bool quiet = false, verbose = false;
  Outputs out;
  int width = 800, height = 800;
  /** Tiles (docs/design.md, "Tiles"): < 0 one piece; 0 a size from `memory_gb`; > 0 the edge. */
  double tile_size = -1.0;
  double memory_gb = 0.0; ///< 0: half the memory available (memoryBudget)
  /** The run tiles itself: the one piece would need more than the memory budget. */
  bool automatic_tiles = false;
  std::string temp_dir;
  /** INPUT is a ribbons PLY (`-o` of an earlier run, tiled or not): drawn as it is. */
  bool ribbons_input = false;
  /** pcd_to_ribbons_mpi: the tiles shared among processes; only rank 0 writes. */
  pcl_ribbons::TileExchange* exchange = nullptr;
  bool writes() const { return !exchange || exchange->rank() == 0; }
  /**
   * pcd_to_ribbons_mpi: the threads rank 0 takes once the others are done (TiledParams::
   * tail_threads), those of the ranks on its machine; 0: --threads.
   */
  int tail_threads = 0;
  /** The threads of what follows the linking in the process that writes. */
  pcl_ribbons::thread_count writingThreads() const
  {
    return tail_threads > 0 ? static_cast<pcl_ribbons::thread_count>(tail_threads)
                            : shared.pipeline.threads;
  }
};

/** What a run made, for the report. */
struct Made
{
  std::size_t points = 0, valid = 0, lod_points = 0;
  std::size_t duplicates = 0; ///< rows repeating an earlier row's point (one node a point)
  std::size_t outliers = 0;   ///< rows --remove-outliers took out
  pcl_ribbons::EstimationReport cautions; ///< what the estimation found wrong with the input
  int threads_used = 0;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero(); ///< the input's coordinates less the outputs'
  RibbonFigures figures;
  Timings t;
  double total = 0.0;
  std::vector<std::string> written;
  /** The pictures' camera and why (the first line); empty where nothing was drawn. */
  CameraChoice camera;
  bool contours = false; ///< silhouettes drawn as contour lines (drawnStyle)
};

inline double
seconds(const std::chrono::steady_clock::time_point& t0)
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

inline bool
endsWith(const std::string& s, const std::string& tail)
{
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

/** Parses and checks the command line; returns -1 to go on, or the exit code (request.cpp). */
/** What one rank did (the stats' "mpi"): gathered on rank 0 at the end of the run. */
struct RankReport
{
  double bytes_read = 0;       ///< of the input, over every pass
  double bytes_sent = 0;       ///< given to allGather, over every round
  double exchange_seconds = 0; ///< in allGather: sending, and waiting for the other ranks
  double seconds = 0;          ///< the whole run
  /** The tiled run's stages on this rank (TiledResult's seconds), exchanges included. */
  double binning_seconds = 0, tiles_seconds = 0, linking_seconds = 0, writing_seconds = 0;
  double exchanges = 0; ///< collective calls (the tests' faults are told one)
};

int parse(int argc, char** argv, Request& q, OutputFiles& files);

/** The bytes a run may use: --memory, or half of what is available (tiled_run.cpp). */
double memoryBudget(const Request& q);

/**
 * Without --tile-size: where the one piece would need more than memoryBudget and its
 * neighbourhood is k nearest, up to what the tiles' memory model covers, the run is tiled
 * (tile_size 0, automatic_tiles) and says so in one line (tiled_run.cpp).
 */
void tileWhereNeeded(Request& q);

/**
 * Reads, estimates, links, decimates, draws and writes; every output goes to its temporary in
 * `files`, and all are put in place at the end (whole_run.cpp).
 */
Made run(const Request& q, OutputFiles& files);

/**
 * The tiled run (docs/design.md, "Tiles"): ribbons PLY and statistics, in bounded memory
 * (tiled_run.cpp).
 */
Made runTiled(const Request& q, OutputFiles& files);

/** --frames: the input with the frame fields, as a binary PCD (frames_pcd.cpp). */
void writeFrames(const std::string& path, const LoadedCloud& cloud, const PipelineResult& r);

/** Every option that changes a result, so that a run can be repeated from its stats. */
nlohmann::ordered_json parametersJson(const Request& q);

/** The stats file's head: version, input, parameters, points, the sets' figures, lod. */
nlohmann::ordered_json statsHead(const Request& q,
                                 const Made& m,
                                 nlohmann::ordered_json parameters);

/**
 * Every second of the run: the stages, the statistics (the figures and the file), and what none
 * of them covers (`other`), so that `total` is their sum.
 */
nlohmann::ordered_json timingsJson(const Timings& t, double statistics, double total);

/**
 * The camera a picture was drawn with, in the input's coordinates (`origin` added back): eye,
 * focal point, up, the vertical view angle and the picture's size; which camera it is and why, and
 * for silhouettes whether they are contours or fins (stats_report.cpp).
 */
nlohmann::ordered_json cameraJson(const pcl_ribbons::Camera& camera,
                                  const Eigen::Vector3d& origin,
                                  const Request& q,
                                  const Made& m);

/** The summary on stdout. */
void report(const Request& q, const Made& m);

} // namespace ribbons_app::pcd_to_ribbons
