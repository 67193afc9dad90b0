// pcd_to_ribbons_mpi's exchange over MPI_COMM_WORLD (built with PCL_RIBBONS_MPI only).
#include "mpi_exchange.h"

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>

#include <mpi.h>
#include <sched.h>

#include "app_common.h"

namespace ribbons_app::pcd_to_ribbons {

MpiExchange::MpiExchange()
{
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
}

namespace {

/**
 * The exchange at which a test's variable ("R" or "R:N": rank R, at its N-th exchange, the second
 * without N) tells this rank to fail; 0: never.
 */
std::uint64_t
toldAt(const char* variable, int rank)
{
  const char* told = std::getenv(variable);
  if (!told || std::atoi(told) != rank)
    return 0;
  const char* at = std::strchr(told, ':');
  return at ? std::strtoull(at + 1, nullptr, 10) : 2;
}

} // namespace

void
MpiExchange::failWhereTold()
{
  // For the tests: a rank that fails (or is killed, as by the out-of-memory killer) at the
  // exchange it is told, while the others wait for it.
  static const std::uint64_t fail_at = toldAt("PCL_RIBBONS_MPI_TEST_FAIL_RANK", rank_);
  static const std::uint64_t kill_at = toldAt("PCL_RIBBONS_MPI_TEST_KILL_RANK", rank_);
  ++exchanges_;
  if (exchanges_ == kill_at)
    std::raise(SIGKILL);
  if (exchanges_ == fail_at)
    throw Failure(internal,
                  "this rank was told to fail at its exchange " + std::to_string(fail_at) +
                    " (PCL_RIBBONS_MPI_TEST_FAIL_RANK).");
}

std::vector<char>
MpiExchange::allGather(const std::vector<char>& mine)
{
  failWhereTold();
  const auto t0 = std::chrono::steady_clock::now();
  std::uint64_t n = mine.size();
  sent_ += n;
  std::vector<std::uint64_t> sizes(static_cast<std::size_t>(size_));
  MPI_Allgather(&n, 1, MPI_UINT64_T, sizes.data(), 1, MPI_UINT64_T, MPI_COMM_WORLD);
  std::vector<std::uint64_t> offset(sizes.size() + 1, 0);
  for (std::size_t r = 0; r < sizes.size(); ++r)
    offset[r + 1] = offset[r] + sizes[r];
  std::vector<char> all(offset.back());
  const std::uint64_t piece = (std::uint64_t{ 1 } << 30) / static_cast<std::uint64_t>(size_);
  std::vector<int> counts(sizes.size()), displs(sizes.size());
  std::vector<char> buffer;
  for (std::uint64_t done = 0;; done += piece) {
    int total = 0;
    for (std::size_t r = 0; r < sizes.size(); ++r) {
      counts[r] = static_cast<int>(std::min(piece, sizes[r] > done ? sizes[r] - done : 0));
      displs[r] = total;
      total += counts[r];
    }
    if (total == 0)
      break;
    buffer.resize(static_cast<std::size_t>(total));
    MPI_Allgatherv(mine.data() + std::min<std::uint64_t>(done, n),
                   counts[static_cast<std::size_t>(rank_)],
                   MPI_BYTE,
                   buffer.data(),
                   counts.data(),
                   displs.data(),
                   MPI_BYTE,
                   MPI_COMM_WORLD);
    for (std::size_t r = 0; r < sizes.size(); ++r)
      if (counts[r] > 0) // a rank with nothing this piece: no pointer for memcpy
        std::memcpy(all.data() + offset[r] + done,
                    buffer.data() + displs[r],
                    static_cast<std::size_t>(counts[r]));
  }
  exchange_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return all;
}

std::vector<char>
MpiExchange::gatherOnFirst(const std::vector<char>& mine)
{
  failWhereTold();
  const auto t0 = std::chrono::steady_clock::now();
  std::uint64_t n = mine.size();
  sent_ += rank_ == 0 ? 0 : n;
  std::vector<std::uint64_t> sizes(rank_ == 0 ? static_cast<std::size_t>(size_) : 0);
  MPI_Gather(&n, 1, MPI_UINT64_T, sizes.data(), 1, MPI_UINT64_T, 0, MPI_COMM_WORLD);
  std::vector<std::uint64_t> offset(sizes.size() + 1, 0);
  for (std::size_t r = 0; r < sizes.size(); ++r)
    offset[r + 1] = offset[r] + sizes[r];
  std::vector<char> all(offset.back());
  // Each rank's bytes in pieces that MPI's int counts can take, straight to their place.
  const int piece = 1 << 30;
  for (int r = 1; r < size_; ++r) {
    if (rank_ != 0 && rank_ != r)
      continue;
    const std::uint64_t count = rank_ == 0 ? sizes[static_cast<std::size_t>(r)] : n;
    for (std::uint64_t done = 0; done < count; done += piece) {
      const int part = static_cast<int>(std::min<std::uint64_t>(piece, count - done));
      if (rank_ == 0)
        MPI_Recv(all.data() + offset[static_cast<std::size_t>(r)] + done,
                 part,
                 MPI_BYTE,
                 r,
                 0,
                 MPI_COMM_WORLD,
                 MPI_STATUS_IGNORE);
      else
        MPI_Send(mine.data() + done, part, MPI_BYTE, 0, 0, MPI_COMM_WORLD);
    }
  }
  if (rank_ == 0 && n > 0)
    std::memcpy(all.data(), mine.data(), n);
  exchange_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return all;
}

int
MpiExchange::threadsOfMachine(int mine) const
{
  MPI_Comm machine;
  MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, rank_, MPI_INFO_NULL, &machine);
  int sum = mine;
  MPI_Allreduce(&mine, &sum, 1, MPI_INT, MPI_SUM, machine);
  MPI_Comm_free(&machine);
  // Bound to fewer processors (mpirun's --bind-to core), more threads would only share them.
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  const int cpus =
    ::sched_getaffinity(0, sizeof allowed, &allowed) == 0 ? CPU_COUNT(&allowed) : mine;
  return std::max(mine, std::min(sum, cpus));
}

double
MpiExchange::fromFirst(double value) const
{
  MPI_Bcast(&value, 1, MPI_DOUBLE, 0, MPI_COMM_WORLD);
  return value;
}

std::vector<RankReport>
MpiExchange::gather(const RankReport& mine) const
{
  constexpr int fields = 9;
  const double values[fields] = { mine.bytes_read,      mine.bytes_sent,      mine.exchange_seconds,
                                  mine.seconds,         mine.binning_seconds, mine.tiles_seconds,
                                  mine.linking_seconds, mine.writing_seconds, mine.exchanges };
  std::vector<double> all(rank_ == 0 ? fields * static_cast<std::size_t>(size_) : 0);
  MPI_Gather(values, fields, MPI_DOUBLE, all.data(), fields, MPI_DOUBLE, 0, MPI_COMM_WORLD);
  std::vector<RankReport> reports;
  for (std::size_t at = 0; at < all.size(); at += fields)
    reports.push_back({ all[at],
                        all[at + 1],
                        all[at + 2],
                        all[at + 3],
                        all[at + 4],
                        all[at + 5],
                        all[at + 6],
                        all[at + 7],
                        all[at + 8] });
  return reports;
}

} // namespace ribbons_app::pcd_to_ribbons
