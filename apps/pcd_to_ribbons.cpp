// pcd_to_ribbons: a point cloud (.pcd or .ply) in; ribbons, frames, pictures and statistics out.
//
//   pcd_to_ribbons INPUT [-o ribbons.ply|.vtp] [--frames frames.pcd] [--png picture.png]
//                  [--svg picture.svg] [--stats stats.json] [options]
//
// Run with --help for every option, its default, and the exit codes.
//
// This file holds the two programs' main(): pcd_to_ribbons, and pcd_to_ribbons_mpi where
// PCL_RIBBONS_MPI is defined; pcd_to_ribbons.h names the parts they share.
#include <cstdio>
#include <string>

#include <fcntl.h>
#include <unistd.h>

#ifdef PCL_RIBBONS_MPI
#include <mpi.h>
#endif

#include <pcl/console/print.h>

#include <pcl_ribbons/errors.h>

#include "app_common.h"
#include "output_files.h"
#include "pcd_to_ribbons.h"
#ifdef PCL_RIBBONS_MPI
#include "mpi_exchange.h"
#endif

using namespace ribbons_app;
using namespace ribbons_app::pcd_to_ribbons;

#ifdef PCL_RIBBONS_MPI
int
main(int argc, char** argv)
{
  MPI_Init(&argc, &argv);
  MpiExchange exchange;
  Request q;
  q.exchange = &exchange;
  const std::string name = exchange.rank() == 0
                             ? "pcd_to_ribbons_mpi"
                             : "pcd_to_ribbons_mpi (rank " + std::to_string(exchange.rank()) + ")";
  OutputFiles files({});
  // Every rank parses the same line: only rank 0 says what is wrong with it.
  int saved_err = -1;
  if (exchange.rank() != 0) {
    std::fflush(stderr);
    saved_err = ::dup(STDERR_FILENO);
    const int null = ::open("/dev/null", O_WRONLY);
    ::dup2(null, STDERR_FILENO);
    ::close(null);
  }
  const int parsed = runTool(name.c_str(), [&] { return parse(argc, argv, q, files); });
  if (saved_err >= 0) {
    std::fflush(stderr);
    ::dup2(saved_err, STDERR_FILENO);
    ::close(saved_err);
  }
  if (parsed >= 0) {
    MPI_Finalize();
    return parsed;
  }
  if (q.tile_size < 0.0)
    q.tile_size = 0.0; // tiles are the point of this tool: sized from --memory
  q.tail_threads =
    exchange.threadsOfMachine(pcl_ribbons::resolveThreadCount(q.shared.pipeline.threads));
  // One memory budget for all (rank 0's), so that all choose the same tiles.
  q.memory_gb = exchange.fromFirst(memoryBudget(q)) / 1e9;
  if (exchange.rank() != 0)
    q.quiet = true;
  const int code = runTool(name.c_str(), [&] {
    pcl::console::setVerbosityLevel(q.verbose ? pcl::console::L_WARN : pcl::console::L_ALWAYS);
    try {
      const Made m = runTiled(q, files);
      if (q.writes())
        report(q, m);
    } catch (const pcl_ribbons::RibbonFileError& e) {
      throw Failure(unwritable_output, files.withTargetNames(e.what()));
    }
    return static_cast<int>(ok);
  });
  if (code != 0) {
    // The others wait in a collective call: stop them all, with this rank's code.
    std::fprintf(stderr, "%s: stopping every rank.\n", name.c_str());
    std::fflush(stderr);
    MPI_Abort(MPI_COMM_WORLD, code);
  }
  MPI_Finalize();
  return 0;
}
#else
int
main(int argc, char** argv)
{
  Request q;
  OutputFiles files({});
  // Whatever fails, the temporaries go (OutputFiles' destructor) and older files stay.
  return runTool("pcd_to_ribbons", [&] {
    const int code = parse(argc, argv, q, files);
    if (code >= 0)
      return code;
    pcl::console::setVerbosityLevel(q.verbose ? pcl::console::L_WARN : pcl::console::L_ALWAYS);
    tileWhereNeeded(q);
    try {
      report(q, q.tile_size >= 0.0 ? runTiled(q, files) : run(q, files));
    } catch (const pcl_ribbons::RibbonFileError& e) {
      // A file that could not be written is named as the user named it, not by its temporary.
      throw Failure(unwritable_output, files.withTargetNames(e.what()));
    }
    return static_cast<int>(ok);
  });
}
#endif
