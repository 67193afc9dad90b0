// A tile's neighbour stage (docs/design.md, "Tiles"): its halo, widened until its core's
// neighbours are exact, the few far points searched on their own in the whole cloud, the finished
// tiles' frames; and the cloud's samples (median H_p, depth steps).
#include "tiled_run.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <numeric>
#include <unordered_map>

#include "estimation/stages.h"
#include "estimation/grid_knn.h"
#include <pcl_ribbons/errors.h>

namespace pcl_ribbons {
namespace tiles {

namespace {

/**
 * Levels of searchOnTheirOwn: the rows, then the nodes among each level's k nearest (a stray's
 * decision reads its k nearest' H_p, and theirs; chosen as measured: docs/tuning.md).
 */
constexpr int own_search_depth = 4;

} // namespace

std::size_t
TiledRun::tileOfNode(std::size_t node) const
{
  return static_cast<std::size_t>(std::upper_bound(firsts_.begin(), firsts_.end(), node) -
                                  firsts_.begin() - 1);
}

/**
 * Tile t's typical distance to its ask-th nearest (its halo's start, and the start of the
 * searches on their own from its points), made once; filled serially.
 */
double
TiledRun::tileReach(std::size_t t)
{
  if (reach_of_[t] < 0.0)
    reach_of_[t] = detail::typicalReach(whole_.xyz[tiles_[t].first].data(), tiles_[t].count, ask_);
  return reach_of_[t];
}

/**
 * The `ask_n` nearest other nodes of `node` in the whole cloud, nearest first (ties to the lower
 * node), as (squared distance, node): every node within a ball that grows from `radius` until it
 * holds them; distances as the search rounds them (centred, summed alike). `ask_n` 0: every
 * node within `radius`, the ball not grown.
 */
Found
TiledRun::nearestInWhole(std::size_t node, double radius, std::size_t ask_n) const
{
  const Eigen::Vector3f q = whole_.xyz[node] - centre_;
  std::vector<std::pair<float, std::uint32_t>> found;
  const double extent = (hi_ - lo_).norm();
  double r = radius > 0.0 && std::isfinite(radius) ? radius : grid_.size / 8;
  for (;;) {
    found.clear();
    const Eigen::Vector3f& p = whole_.xyz[node];
    const auto c0 = grid_.coord(p.x() - r, p.y() - r, p.z() - r);
    const auto c1 = grid_.coord(p.x() + r, p.y() + r, p.z() + r);
    const float r2 = static_cast<float>(r * r);
    const Eigen::Vector3d blo = p.cast<double>() - Eigen::Vector3d::Constant(r);
    const Eigen::Vector3d bhi = p.cast<double>() + Eigen::Vector3d::Constant(r);
    const auto scan = [&](const Tile& t) {
      eachNodeInSubsMeeting(t, grid_.tileLo(t.cell), grid_.size, blo, bhi, [&](std::size_t i) {
        if (i == node)
          return;
        const Eigen::Vector3f x_c = whole_.xyz[i] - centre_;
        const float dx = q[0] - x_c[0], dy = q[1] - x_c[1], dz = q[2] - x_c[2];
        const float d = dx * dx + dy * dy + dz * dz;
        if (d <= r2)
          found.emplace_back(d, static_cast<std::uint32_t>(i));
      });
    };
    // Cell by cell where the ball's box holds fewer cells than there are tiles_ (a ball as wide
    // as a far outlier's would hold billions), else tile by tile.
    double cells = 1.0;
    for (int a = 0; a < 3; ++a)
      cells *= double(c1[a] - c0[a] + 1);
    if (cells <= double(tiles_.size()))
      for (std::int64_t z = c0[2]; z <= c1[2]; ++z)
        for (std::int64_t y = c0[1]; y <= c1[1]; ++y)
          for (std::int64_t x = c0[0]; x <= c1[0]; ++x) {
            const auto it = tile_of_.find(Grid::key({ x, y, z }));
            if (it != tile_of_.end())
              scan(tiles_[it->second]);
          }
    else
      for (const Tile& t : tiles_) {
        const auto c = Grid::coordOf(t.cell);
        if (c[0] >= c0[0] && c[0] <= c1[0] && c[1] >= c0[1] && c[1] <= c1[1] && c[2] >= c0[2] &&
            c[2] <= c1[2])
          scan(t);
      }
    if (ask_n == 0 || found.size() >= ask_n || r >= extent)
      break;
    r *= 2.0;
  }
  const std::size_t keep = ask_n == 0 ? found.size() : std::min(ask_n, found.size());
  std::partial_sort(found.begin(), found.begin() + keep, found.end());
  found.resize(keep);
  return found;
}

/**
 * Rows `few` of a tile (rows whose neighbours may lie outside its box) get their exact neighbours
 * from the whole cloud. The nodes they name that are not rows yet join the halo; those among a
 * row's k nearest get exact neighbours of their own (their H_p and frames are the one piece's),
 * level after level for own_search_depth levels, as a stray's decision reads its k nearest' H_p
 * and, in its second round, whether they were strays, which reads theirs. The others join without
 * neighbours (no frame: positions for the PCA).
 */
void
TiledRun::searchOnTheirOwn(const Tile& tile,
                           std::size_t core,
                           double reach,
                           const std::vector<std::size_t>& few,
                           detail::PointRows& rows,
                           Halo& H,
                           detail::NeighbourTable& table)
{
  std::unordered_map<std::uint32_t, index_t> row_of_node;
  for (std::size_t i = 0; i < H.nodes.size(); ++i)
    row_of_node.emplace(static_cast<std::uint32_t>(H.nodes[i]), static_cast<index_t>(core + i));
  const auto rowOf = [&](std::uint32_t node) {
    if (node >= tile.first && node < tile.first + core)
      return static_cast<index_t>(node - tile.first);
    const auto it = row_of_node.find(node);
    if (it != row_of_node.end())
      return it->second;
    const auto r = static_cast<index_t>(rows.xyz.size());
    rows.xyz.push_back(whole_.xyz[node]);
    rows.finite.push_back(1);
    H.nodes.push_back(static_cast<index_t>(node));
    H.from_done.push_back(tiles_[tileOfNode(node)].round < tile.round);
    row_of_node.emplace(node, r);
    return r;
  };
  std::map<std::size_t, std::vector<std::pair<float, index_t>>> answers; // row -> neighbours
  std::vector<std::size_t> level = few;
  const std::size_t first_added = rows.xyz.size();
  std::vector<std::uint8_t> queued; // per row added: searched, or to be
  for (int depth = 0; depth < own_search_depth && !level.empty(); ++depth) {
    // The level's searches in parallel, then their nodes made rows in order.
    std::vector<std::vector<std::pair<float, std::uint32_t>>> found(level.size());
#pragma omp parallel for num_threads(threads_) schedule(dynamic, 1)
    for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(level.size()); ++i) {
      const std::size_t r = level[static_cast<std::size_t>(i)];
      const std::size_t node = r < core ? tile.first + r : H.nodes[r - core];
      // From the row's farthest so far (its ask_ nearest then lie within), else the tile's
      // typical reach.
      const double start = r < table.rows() && table.count(r) > 0
                             ? std::sqrt(double(table.sqr_distances[table.offsets[r + 1] - 1]))
                             : reach;
      found[static_cast<std::size_t>(i)] = nearestInWhole(node, start, ask_);
    }
    std::vector<std::size_t> next;
    for (std::size_t i = 0; i < level.size(); ++i) {
      auto& mine = answers[level[i]];
      for (std::size_t j = 0; j < found[i].size(); ++j) {
        const auto [d, q] = found[i][j];
        const auto qr = static_cast<std::size_t>(rowOf(q));
        mine.emplace_back(d, static_cast<index_t>(qr));
        // A row added here among the H_p's nearest: its own neighbours at the next level
        // (the stray rule reads only those; the rest are positions for the PCA).
        queued.resize(rows.xyz.size(), 0);
        if (depth + 1 < own_search_depth && qr >= first_added && !queued[qr] &&
            j < static_cast<std::size_t>(est_.k)) {
          queued[qr] = 1;
          next.push_back(qr);
        }
      }
    }
    level = std::move(next);
  }
  // The table again, with the answers in place of the old rows and the new rows after.
  detail::NeighbourTable t;
  t.offsets.assign(rows.xyz.size() + 1, 0);
  for (std::size_t r = 0; r < rows.xyz.size(); ++r) {
    const auto it = answers.find(r);
    if (it != answers.end())
      for (const auto& [d, q] : it->second) {
        t.indices.push_back(q);
        t.sqr_distances.push_back(d);
      }
    else if (r < table.rows())
      for (std::size_t j = table.offsets[r]; j < table.offsets[r + 1]; ++j) {
        t.indices.push_back(table.indices[j]);
        t.sqr_distances.push_back(table.sqr_distances[j]);
      }
    t.offsets[r + 1] = t.indices.size();
  }
  table = std::move(t);
}

/**
 * The cloud's median H_p, which the stray rule compares with (a tile's own rows, dust and all,
 * are not the cloud's), and its share of terraced neighbourhoods (depth steps, which the tiles
 * then mend or not alike): over about 16,384 points spread evenly over the nodes, each with its
 * exact nearest in the whole cloud. One tile takes its own rows', as one piece does.
 */
void
TiledRun::sampleCloud()
{
  if (n_ > 0 && !one_tile_) {
    const std::size_t stride = std::max<std::size_t>(1, n_ / 16384);
    const std::size_t samples = (n_ + stride - 1) / stride;
    const bool radius = est_.radius > 0.0;
    // Each tile's reach before the samples' loop reads them (each from its own points only).
#pragma omp parallel for num_threads(threads_) schedule(dynamic, 1) if (!radius)
    for (std::ptrdiff_t t = 0; t < static_cast<std::ptrdiff_t>(tiles_.size()); ++t)
      if (!radius)
        tileReach(static_cast<std::size_t>(t));
    std::vector<float> h_p(samples, std::numeric_limits<float>::quiet_NaN());
    // Each sample's terrace test (DepthTerrace; `looked` 0 where it had too few neighbours).
    std::vector<detail::DepthTerrace> terrace_of(samples);
    std::vector<std::uint8_t> looked(samples, 0);
    // The given normals' sign check (checkGivenNormalSigns) on the samples and their H_p's
    // nearest, so that every tile takes one verdict.
    std::size_t pairs = 0, opposite = 0, given = 0, facing = 0, facing_origin = 0;
    const auto k_h = static_cast<std::size_t>(est_.k);
    const std::size_t k_ask = std::max(ask_, k_h);
    const Eigen::Vector3d o = sensor_origin_.cast<double>(), a = sensor_axis_.cast<double>();
#pragma omp parallel num_threads(threads_)
    {
      std::vector<Eigen::Vector3d> offsets;
      std::vector<double> depth;
#pragma omp for schedule(dynamic, 64) reduction(+ : pairs, opposite, given, facing, facing_origin)
      for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(samples); ++i) {
        const std::size_t node = static_cast<std::size_t>(i) * stride;
        // With a radius, H_p is the mean distance to every point within it (FrameScale 0).
        const auto found = radius ? nearestInWhole(node, est_.radius, 0)
                                  : nearestInWhole(node, reach_of_[tileOfNode(node)], k_ask);
        if (found.size() < 2)
          continue;
        const std::size_t h_count = radius ? found.size() : std::min(k_h, found.size());
        if (node_vectors_ && take_normals_) {
          detail::GivenSignCounts c;
          countGivenSigns(node, found, h_count, c);
          pairs += c.pairs;
          opposite += c.opposite;
          given += c.given;
          facing += c.facing;
          facing_origin += c.facing_origin;
        }
        double sum = 0.0;
        for (std::size_t j = 0; j < h_count; ++j)
          sum += std::sqrt(static_cast<double>(found[j].first));
        const double h = sum / double(h_count);
        h_p[static_cast<std::size_t>(i)] = static_cast<float>(h);
        if (found.size() >= 8) {
          const Eigen::Vector3d p = whole_.xyz[node].cast<double>();
          offsets.clear();
          for (const auto& [d, q] : found)
            offsets.push_back(whole_.xyz[q].cast<double>() - p);
          terrace_of[static_cast<std::size_t>(i)] =
            detail::terraceOf(offsets, a, h, detail::depth_step_tolerance * (p - o).norm(), depth);
          looked[static_cast<std::size_t>(i)] = 1;
        }
      }
    }
    std::size_t step_sampled = 0;
    std::vector<double> steps, roughness;
    for (std::size_t i = 0; i < samples; ++i)
      if (looked[i]) {
        ++step_sampled;
        if (terrace_of[i].terraced) {
          steps.push_back(terrace_of[i].step / terrace_of[i].h);
          roughness.push_back(terrace_of[i].roughness);
        }
      }
    depth_steps_ = detail::depthStepsOf(std::move(steps), std::move(roughness), step_sampled);
    if (node_vectors_ && take_normals_) {
      const detail::GivenSignCounts signs{ pairs, opposite, given, facing, facing_origin };
      given_signs_dropped_ = signs.signsMeanNothing() ? 1 : 0;
      result_.estimation.normal_signs_dropped = given_signs_dropped_ == 1;
      if (signs.pairs > 0)
        result_.estimation.normals_opposite_share =
          static_cast<double>(signs.opposite) / static_cast<double>(signs.pairs);
    }
    h_p.erase(std::remove_if(h_p.begin(), h_p.end(), [](float x) { return !(x > 0.f); }),
              h_p.end());
    cloud_median_ = detail::medianOf(h_p);
  }
}

/**
 * checkGivenNormalSigns' counts at `node` and its first `h_count` of `found`, from their given
 * normals (a normal that is not finite or zero counts as none), into `c`.
 */
void
TiledRun::countGivenSigns(std::size_t node,
                          const Found& found,
                          std::size_t h_count,
                          detail::GivenSignCounts& c) const
{
  const auto usable = [](const Eigen::Vector3f& n) { return n.allFinite() && n.norm() > 1e-6f; };
  const Eigen::Vector3f n = givenNormal(node);
  if (!usable(n))
    return;
  const Eigen::Vector3f& p = whole_.xyz[node];
  ++c.given;
  c.facing += n.dot(sensor_origin_ - p) >= 0.f ? 1 : 0;
  c.facing_origin += n.dot(p) <= 0.f ? 1 : 0;
  for (std::size_t j = 0; j < h_count; ++j) {
    const Eigen::Vector3f m = givenNormal(found[j].second);
    if (!usable(m))
      continue;
    ++c.pairs;
    c.opposite += n.dot(m) < 0.f ? 1 : 0;
  }
}

/**
 * The farthest of row r's neighbours where a point outside the loaded box [blo, bhi] could be
 * nearer (its neighbours are then not certain to be exact), else -1.
 */
double
TiledRun::farIfCut(const detail::NeighbourTable& table,
                   const detail::PointRows& rows,
                   std::size_t r,
                   const Eigen::Vector3d& blo,
                   const Eigen::Vector3d& bhi) const
{
  const double far = table.count(r) < ask_
                       ? std::numeric_limits<double>::infinity()
                       : std::sqrt(double(table.sqr_distances[table.offsets[r + 1] - 1]));
  double margin = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a)
    margin = std::min({ margin, rows.xyz[r][a] - blo[a], bhi[a] - rows.xyz[r][a] });
  return far >= margin * (1.0 - 1e-6) ? far : -1.0;
}

/**
 * A tile's neighbour stage: its core and every point within a halo around it, widened until the
 * core's neighbours are exact (a few far points searched on their own in the whole cloud); the
 * halo rows of finished tiles bring their final frames and links (the scope).
 */
detail::NeighbourTable
TiledRun::haloSearch(std::size_t ti, detail::StageContext& ctx, Halo& H)
{
  detail::NeighbourTable table;
  std::vector<std::size_t> inexact_rows; // core rows whose neighbours may lie outside
  const double h = loadHalo(ti, ctx, H, table, inexact_rows);
  searchOwnRows(ti, h, inexact_rows, ctx, H, table);
  finishedFrames(tiles_[ti], H, ctx);
  return table;
}

/** The halo loaded and searched, widened until few core rows are inexact; returns its width. */
double
TiledRun::loadHalo(std::size_t ti,
                   detail::StageContext& ctx,
                   Halo& H,
                   detail::NeighbourTable& table,
                   std::vector<std::size_t>& inexact_rows)
{
  const Tile& tile = tiles_[ti];
  const std::size_t core = tile.count;
  const Eigen::Vector3d tlo = grid_.tileLo(tile.cell);
  const Eigen::Vector3d thi = tlo + Eigen::Vector3d::Constant(grid_.size);
  // A radius search is exact for every row within 2 radii of the core in a halo of 3: the core's
  // neighbours, and theirs, which the stray rule reads. k nearest: grown until exact.
  const bool radius = est_.radius > 0.0;
  const double reach = radius ? 0.0 : tileReach(ti);
  double h = radius ? 3.0 * est_.radius : reach > 0 ? 3.0 * reach : grid_.size / 8;
  const double h_cap = radius ? h : 2.0 * grid_.size;
  detail::PointRows& rows = ctx.rows;
  std::vector<index_t>& halo = H.nodes;
  for (;;) {
    halo.clear();
    H.from_done.clear();
    const Eigen::Vector3d blo = tlo - Eigen::Vector3d::Constant(h);
    const Eigen::Vector3d bhi = thi + Eigen::Vector3d::Constant(h);
    eachNodeAround(tile, h, blo, bhi, [&](std::size_t node, const Tile& other) {
      halo.push_back(static_cast<index_t>(node));
      H.from_done.push_back(other.round < tile.round);
    });
    rows.xyz.assign(whole_.xyz.begin() + tile.first, whole_.xyz.begin() + tile.first + core);
    for (const index_t q : halo)
      rows.xyz.push_back(whole_.xyz[q]);
    rows.finite.assign(rows.xyz.size(), 1);
    detail::NeighbourQuery query{ static_cast<int>(ask_), radius ? est_.radius : 0.0 };
    query.centre = &centre_;
    table = detail::searchNeighbours(rows, query, threads_);
    if (radius)
      break;
    // Exact where the farthest of a core point's neighbours is nearer than anything
    // outside the loaded box can be.
    const bool everything = rows.size() == usable_;
    double worst = 0;
    H.inexact = 0;
    inexact_rows.clear();
    for (std::size_t r = 0; r < core && !everything; ++r) {
      const double far = farIfCut(table, rows, r, blo, bhi);
      if (far >= 0.0) {
        ++H.inexact;
        worst = std::max(worst, far);
        inexact_rows.push_back(r);
      }
    }
    // A few points far from the rest (strays: dust, a far outlier) are searched on their own
    // (below): widening the halo for one stray would load the points of many tiles.
    if (H.inexact == 0 || h >= h_cap || H.inexact <= few_inexact(core))
      break;
    ++H.widenings;
    h = std::min(h_cap, std::max(2.0 * h, std::isfinite(worst) ? 1.01 * worst : h_cap));
  }
  return h;
}

/**
 * The few core rows left inexact, and the halo points among any core row's H_p nearest whose own
 * neighbours may lie outside the box (the stray rule compares a point's H_p with theirs), are
 * searched on their own.
 */
void
TiledRun::searchOwnRows(std::size_t ti,
                        double h,
                        const std::vector<std::size_t>& inexact_rows,
                        detail::StageContext& ctx,
                        Halo& H,
                        detail::NeighbourTable& table)
{
  const Tile& tile = tiles_[ti];
  const std::size_t core = tile.count;
  const Eigen::Vector3d tlo = grid_.tileLo(tile.cell);
  const Eigen::Vector3d thi = tlo + Eigen::Vector3d::Constant(grid_.size);
  detail::PointRows& rows = ctx.rows;
  // The few core rows left inexact, and the halo points among any core row's H_p nearest
  // whose own neighbours may lie outside the box (the stray rule compares a point's H_p
  // with theirs), are searched on their own.
  const bool few = inexact_rows.size() <= few_inexact(core);
  const Eigen::Vector3d blo = tlo - Eigen::Vector3d::Constant(h);
  const Eigen::Vector3d bhi = thi + Eigen::Vector3d::Constant(h);
  std::vector<std::uint8_t> listed(rows.size(), 0);
  std::vector<std::size_t> own;
  if (few)
    for (const std::size_t r : inexact_rows) {
      listed[r] = 1;
      own.push_back(r);
    }
  for (std::size_t r = 0; r < core && rows.size() < usable_; ++r)
    for (std::size_t j = table.offsets[r];
         j < std::min(table.offsets[r + 1], table.offsets[r] + std::size_t(est_.k));
         ++j) {
      const auto q = static_cast<std::size_t>(table.indices[j]);
      if (q < core || listed[q])
        continue;
      if (farIfCut(table, rows, q, blo, bhi) >= 0.0) {
        listed[q] = 1;
        own.push_back(q);
      }
    }
  if (!own.empty()) {
    searchOnTheirOwn(tile, core, tileReach(ti), own, rows, H, table);
    if (few)
      H.inexact = 0;
  }
}

/** The halo points of tiles done before: their final frames and links, for the scope. */
void
TiledRun::finishedFrames(const Tile& tile, const Halo& H, detail::StageContext& ctx)
{
  const std::size_t core = tile.count;
  // The records of the halo points of tiles done before (their final frames and links).
  std::vector<FrameRecord> done_rec(H.nodes.size());
  for (std::size_t i = 0; i < H.nodes.size();) {
    if (!H.from_done[i]) {
      ++i;
      continue;
    }
    std::size_t j = i + 1; // a run of consecutive nodes, read at once
    while (j < H.nodes.size() && H.from_done[j] && H.nodes[j] == H.nodes[j - 1] + 1)
      ++j;
    frames_file_->readAt(std::uint64_t(H.nodes[i]) * sizeof(FrameRecord),
                         done_rec.data() + i,
                         (j - i) * sizeof(FrameRecord));
    i = j;
  }
  for (std::size_t m = 0; m < H.nodes.size(); ++m) {
    if (!H.from_done[m])
      continue;
    const FrameRecord& f = done_rec[m];
    detail::FinishedFrame fin;
    fin.row = static_cast<index_t>(core + m);
    fin.alpha1 = Eigen::Vector3f(f.a1[0], f.a1[1], f.a1[2]);
    fin.alpha2 = Eigen::Vector3f(f.a2[0], f.a2[1], f.a2[2]);
    fin.alpha3 = Eigen::Vector3f(f.a3[0], f.a3[1], f.a3[2]);
    fin.valid = f.valid != 0;
    fin.oriented = f.oriented != 0;
    fin.mutual = f.mutual;
    for (int sl = 0; sl < 4; ++sl) {
      const auto g = static_cast<std::size_t>(f.link[sl]);
      fin.core_link[sl] = g >= tile.first && g < tile.first + core
                            ? static_cast<index_t>(g - tile.first)
                            : index_t{ -1 };
    }
    ctx.scope.finished.push_back(fin);
  }
}

} // namespace tiles
} // namespace pcl_ribbons
