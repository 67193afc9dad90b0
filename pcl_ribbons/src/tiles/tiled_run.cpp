// A tiled run (docs/design.md, "Tiles"): its phases in order (run), then, after the tiles
// (tile_rounds.cpp), linking of the whole cloud and the rows written in row order through
// buckets on disk. The bounds, bins and nodes are in tile_bins.cpp.
#include "tiled_run.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <utility>

#include "estimation/stages.h"
#include "estimation/grid_knn.h"
#include "heap_reuse.h"
#include <pcl_ribbons/errors.h>

namespace pcl_ribbons {
namespace tiles {

TiledRun::TiledRun(PointSource& source, const TiledParams& params, TiledRibbonWriter& writer)
  : source_(source)
  , params_(params)
  , est_(params.estimation)
  , writer_(writer)
  , report_{ params }
{
  if (!(params.tile_size > 0.0) || !std::isfinite(params.tile_size))
    detail::throwInvalidInput("computeTiledRibbons: the tile size must be a positive number.");
  if (est_.radius > 0.0 ? !std::isfinite(est_.radius) || est_.k != 0
                        : est_.k < 1 || est_.wide_k < 0)
    detail::throwInvalidInput("computeTiledRibbons: k must be at least 1 and wide_k at least 0 "
                              "(or k 0 with a finite radius).");
  if (est_.field == DirectionField::input && !source.hasDirections())
    detail::throwInvalidInput("computeTiledRibbons: the source gives no direction field to "
                              "follow (DirectionField::input needs dir_x, dir_y, dir_z).");
  take_normals_ = est_.use_input_normals && source.hasNormals();
  take_directions_ = est_.field == DirectionField::input;
  if (!params.want_u && !params.want_v)
    detail::throwInvalidInput("computeTiledRibbons: neither u- nor v-ribbons are asked for.");
  threads_ = detail::resolveThreadCount(est_.threads);
  ask_ = static_cast<std::size_t>(est_.searchedNeighbours());
  result_.estimation.threads_used = threads_;
  result_.estimation.searched = ask_;
}

TiledResult
TiledRun::run()
{
  t0_ = std::chrono::steady_clock::now();
  readBounds();
  binPoints();
  makeTiles();
  assignRounds();
  makeNodes();
  result_.seconds_binning = seconds(t0_);

  t0_ = std::chrono::steady_clock::now();
  {
    const HeapReuse reuse(params_.reuse_tile_pages);
    prepareRounds();
    sampleCloud();
    estimateTiles();
  }
  result_.seconds_estimation = seconds(t0_);
  if (keeps_graph_)
    dropLinksToStrays();
  linkWhole();
  if (!keeps_output_)
    return result_; // rank 0 writes
  writeAll();
  return result_;
}

/**
 * 4. A link to a point without a frame: a halo point that one tile framed and its own tile found
 * a stray (or the other way round). In one piece no link names such a point.
 */
void
TiledRun::dropLinksToStrays()
{
  for (std::size_t node = 0; node < n_; ++node)
    for (std::vector<index_t>* l : { &whole_.left, &whole_.right, &whole_.up, &whole_.down }) {
      index_t& q = (*l)[node];
      if (whole_.valid[node] && !whole_.valid[static_cast<std::size_t>(q)]) {
        q = static_cast<index_t>(node);
        ++result_.links_to_strays;
      }
    }
}

namespace {

/** A ribbon set's ribbons and statistics as bytes (what rank 1 sends rank 0). */
std::vector<char>
setBytes(const RibbonSet& set, const RibbonStatistics& stats)
{
  const std::uint64_t counts[2] = { set.size(), set.points.size() };
  std::vector<char> bytes(sizeof stats + sizeof counts + set.offsets.size() * sizeof(std::size_t) +
                          set.points.size() * sizeof(index_t));
  char* at = bytes.data();
  for (const auto& [from, n] : { std::pair<const void*, std::size_t>{ &stats, sizeof stats },
                                 { counts, sizeof counts },
                                 { set.offsets.data(), set.offsets.size() * sizeof(std::size_t) },
                                 { set.points.data(), set.points.size() * sizeof(index_t) } }) {
    detail::copyBytes(at, from, n);
    at += n;
  }
  return bytes;
}

/** setBytes' set back, indexed over `nodes` nodes. */
void
setFromBytes(const std::vector<char>& bytes,
             std::size_t nodes,
             RibbonSet& set,
             RibbonStatistics& stats)
{
  std::uint64_t counts[2];
  if (bytes.size() < sizeof stats + sizeof counts)
    throw std::logic_error("computeTiledRibbons: rank 1 sent no v-ribbons.");
  const char* at = bytes.data();
  std::memcpy(&stats, at, sizeof stats);
  std::memcpy(counts, at + sizeof stats, sizeof counts);
  at += sizeof stats + sizeof counts;
  // The sizes must be what setBytes wrote: a short or long message is a broken exchange.
  const std::uint64_t body = bytes.size() - sizeof stats - sizeof counts;
  if (counts[0] >= body / sizeof(std::size_t) || counts[1] > body / sizeof(index_t) ||
      body != (counts[0] + 1) * sizeof(std::size_t) + counts[1] * sizeof(index_t))
    throw std::logic_error("computeTiledRibbons: rank 1's v-ribbons came with the wrong size.");
  set.offsets.resize(static_cast<std::size_t>(counts[0]) + 1);
  set.points.resize(static_cast<std::size_t>(counts[1]));
  detail::copyBytes(set.offsets.data(), at, set.offsets.size() * sizeof(std::size_t));
  at += set.offsets.size() * sizeof(std::size_t);
  detail::copyBytes(set.points.data(), at, set.points.size() * sizeof(index_t));
  set.direction = RibbonDirection::v;
  set.indexPoints(nodes);
}

} // namespace

/**
 * 4. Whether rank 1 links the v-ribbons while rank 0 links the u-ribbons: with both sets asked
 * for and two processes or more, so that neither set waits for the other on one thread.
 */
bool
TiledRun::linksVElsewhere() const
{
  return params_.exchange && params_.exchange->size() > 1 && params_.want_u && params_.want_v;
}

/**
 * 4. The sets asked for here, and their statistics. The two are independent
 * (RibbonLinker::compute(u, v)): on two threads at once, each section's exception (a bad graph,
 * memory) kept and thrown after them.
 */
void
TiledRun::linkSets(bool u, bool v)
{
  std::exception_ptr failed[2];
  thread_count share[2] = { static_cast<thread_count>(threads_), 0 };
  if (u && v)
    detail::shareThreads(static_cast<thread_count>(threads_), share[0], share[1]);
  else
    share[1] = share[0];
  const auto linkOne = [&](int which) {
    try {
      const RibbonDirection dir = which == 0 ? RibbonDirection::u : RibbonDirection::v;
      RibbonSet& set = which == 0 ? u_ : v_;
      set = detail::linkRibbonsOnLinks(whole_, dir, params_.linker, share[which]);
    } catch (...) {
      failed[which] = std::current_exception();
    }
  };
  const bool both = u && v;
#pragma omp parallel sections num_threads(both ? std::min(threads_, 2) : 1)
  {
#pragma omp section
    if (u)
      linkOne(0);
#pragma omp section
    if (v)
      linkOne(1);
  }
  for (const std::exception_ptr& e : failed)
    if (e)
      std::rethrow_exception(e);
  // The statistics once both sets are linked, each on every thread: the thread that linked the
  // quicker set does not wait for the other.
  if (u)
    result_.u = computeRibbonStatistics(u_, whole_, static_cast<thread_count>(threads_));
  if (v)
    result_.v = computeRibbonStatistics(v_, whole_, static_cast<thread_count>(threads_));
}

/** 4. Rank 1's v-ribbons and their statistics to rank 0 (collective: every rank calls it). */
void
TiledRun::gatherV()
{
  const bool sends = params_.exchange->rank() == 1;
  const std::vector<char> got =
    params_.exchange->gatherOnFirst(sends ? setBytes(v_, result_.v) : std::vector<char>{});
  if (sends)
    v_ = RibbonSet{};
  if (keeps_output_)
    setFromBytes(got, n_, v_, result_.v);
}

/**
 * 4. Ribbons over the whole cloud (Alg. 2, §3.2.2) and their statistics: both sets here, or u on
 * rank 0 and v on rank 1 (linksVElsewhere), rank 1's then sent to rank 0.
 */
void
TiledRun::linkWhole()
{
  t0_ = std::chrono::steady_clock::now();
  report_("linking ribbons", 0.0);
  result_.has_u = params_.want_u;
  result_.has_v = params_.want_v;
  // Once the other processes are done, what is left here may take their threads.
  const auto takeTailThreads = [&] {
    if (params_.tail_threads > 0)
      threads_ = detail::resolveThreadCount(static_cast<thread_count>(params_.tail_threads));
  };
  if (!linksVElsewhere()) {
    if (keeps_output_) {
      takeTailThreads(); // the others link nothing
      linkSets(params_.want_u, params_.want_v);
    }
  }
  else {
    const int rank = params_.exchange->rank();
    linkSets(rank == 0, rank == 1);
    gatherV();
  }
  if (!keeps_output_) {
    whole_ = RibbonGraph{};
    result_.seconds_linking = seconds(t0_);
    return;
  }
  takeTailThreads();
  if (params_.want_u && params_.want_v)
    result_.uv_abs_cos = meanUVAbsCos(u_, v_, whole_, static_cast<thread_count>(threads_));
  result_.estimation.float_step = floatStepOverSpacing(whole_);
  // The links stay for the rows (a later tile may have changed a done tile's): 16 bytes a point.
  final_links_[0] = std::move(whole_.left);
  final_links_[1] = std::move(whole_.right);
  final_links_[2] = std::move(whole_.up);
  final_links_[3] = std::move(whole_.down);
  final_xyz_ = std::move(whole_.xyz); // the rows' positions, 12 bytes a point
  whole_ = RibbonGraph{};
  std::uint64_t cross = 0;
#pragma omp parallel for num_threads(threads_) schedule(static, 65536) reduction(+ : cross)
  for (std::ptrdiff_t at = 0; at < static_cast<std::ptrdiff_t>(n_); ++at) {
    const auto node = static_cast<std::size_t>(at);
    const auto own = tileOfNode(node);
    for (const auto& l : final_links_) {
      const auto q = static_cast<std::size_t>(l[node]);
      cross += q != node && tileOfNode(q) != own;
    }
  }
  result_.cross_tile_links += cross;
  for (RibbonSet* s : { &u_, &v_ }) {
    std::vector<index_t>().swap(s->ribbon_of);
    std::vector<index_t>().swap(s->position_of);
  }
  result_.seconds_linking = seconds(t0_);
}

/** 5. The rows in row order, bucket after bucket; then the ribbons. */
void
TiledRun::writeAll()
{
  t0_ = std::chrono::steady_clock::now();
  report_("writing", 0.0);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  writer_.begin(result_.rows, u_.size() + v_.size());
  std::vector<OutRecord> recs;
  std::vector<FrameRow> out_rows;
  for (std::size_t b = 0; b < buckets_; ++b) {
    const std::size_t first = b * bucket_rows;
    const std::size_t count = std::min<std::size_t>(bucket_rows, result_.rows - first);
    out_rows.resize(count);
#pragma omp parallel for num_threads(threads_) schedule(static, 16384)
    for (std::ptrdiff_t at = 0; at < static_cast<std::ptrdiff_t>(count); ++at) {
      // A row without a node (not finite), as RibbonEstimation writes it.
      const auto i = static_cast<std::size_t>(at);
      FrameRow& f = out_rows[i];
      f.x = f.y = f.z = nan;
      for (int c = 0; c < 3; ++c)
        f.normal[c] = f.u[c] = f.v[c] = nan;
      f.scale = f.curvature = nan;
      f.left = f.right = f.up = f.down = static_cast<index_t>(first + i);
      f.valid = f.oriented = f.repeats = 0;
    }
    out_->readOnce(b, recs);
    // Each record fills its own row (a row has one record), scattered reads of the node arrays.
#pragma omp parallel for num_threads(threads_) schedule(static, 4096)
    for (std::ptrdiff_t at = 0; at < static_cast<std::ptrdiff_t>(recs.size()); ++at) {
      const OutRecord& o = recs[static_cast<std::size_t>(at)];
      FrameRow f{};
      const Eigen::Vector3f& p = final_xyz_[o.node];
      f.x = p.x();
      f.y = p.y();
      f.z = p.z();
      for (int c = 0; c < 3; ++c) {
        f.normal[c] = o.normal[c];
        f.u[c] = o.u[c];
        f.v[c] = o.v[c];
      }
      f.scale = o.scale;
      f.curvature = o.curvature;
      f.valid = o.valid;
      f.oriented = o.oriented;
      f.left = row_of_[final_links_[0][o.node]];
      f.right = row_of_[final_links_[1][o.node]];
      f.up = row_of_[final_links_[2][o.node]];
      f.down = row_of_[final_links_[3][o.node]];
      if (!f.valid) // without a frame, a point's later row links to itself, as the first does
        f.left = f.right = f.up = f.down = static_cast<index_t>(o.row);
      f.repeats = static_cast<std::uint8_t>(row_of_[o.node] != static_cast<index_t>(o.row));
      out_rows[o.row - first] = f;
    }
    writer_.frames(out_rows.data(), count);
    report_("writing", double(b + 1) / double(buckets_ + 1));
  }
  std::vector<index_t> ribbon_rows;
  for (const RibbonSet* s : { &u_, &v_ })
    for (std::size_t r = 0; r < s->size(); ++r) {
      const RibbonView rib = (*s)[r];
      ribbon_rows.resize(rib.size());
      for (std::size_t i = 0; i < rib.size(); ++i)
        ribbon_rows[i] = row_of_[rib[i]];
      writer_.ribbon(s->direction, ribbon_rows.data(), ribbon_rows.size());
    }
  writer_.commit();
  result_.seconds_writing = seconds(t0_);
  report_("writing", 1.0);
}

} // namespace tiles
} // namespace pcl_ribbons
