// pcd_to_ribbons_mpi's exchange: the tiles of a round shared among the processes over MPI.
#pragma once

#include <vector>

#include <pcl_ribbons/tiled_ribbons.h>

#include "pcd_to_ribbons.h"

namespace ribbons_app::pcd_to_ribbons {

/** The tiles of a round shared over MPI_COMM_WORLD, in pieces that MPI's int counts can take. */
class MpiExchange : public pcl_ribbons::TileExchange
{
public:
  MpiExchange();
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  std::vector<char> allGather(const std::vector<char>& mine) override;
  std::vector<char> gatherOnFirst(const std::vector<char>& mine) override;
  std::uint64_t bytesSent() const { return sent_; }
  double exchangeSeconds() const { return exchange_seconds_; }
  /** allGather and gatherOnFirst calls so far. */
  std::uint64_t exchanges() const { return exchanges_; }
  /** Every rank's `mine`, in rank order, on rank 0; empty on the others (collective). */
  std::vector<RankReport> gather(const RankReport& mine) const;
  /**
   * The threads of the ranks on this rank's machine, `mine` each, added, at most the processors
   * this process may run on and at least `mine` (collective).
   */
  int threadsOfMachine(int mine) const;
  /** Rank 0's `value` on every rank (collective). */
  double fromFirst(double value) const;

private:
  /**
   * Counts the exchanges, and makes the fault the tests ask for (PCL_RIBBONS_MPI_TEST_FAIL_RANK,
   * _KILL_RANK: "R" for rank R at its second exchange, "R:N" at its N-th).
   */
  void failWhereTold();

  int rank_ = 0, size_ = 1;
  std::uint64_t exchanges_ = 0;
  std::uint64_t sent_ = 0;
  double exchange_seconds_ = 0;
};

} // namespace ribbons_app::pcd_to_ribbons
