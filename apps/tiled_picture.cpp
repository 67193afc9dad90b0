#include "tiled_picture.h"
#include "scratch.h"

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>

#include <pcl_ribbons/errors.h>
#include <pcl_ribbons/files.h>
#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/svg_export.h>

namespace ribbons_app {

namespace {

/** Positions kept for the camera's fit: every row up to this many, else an even sample. */
constexpr std::uint64_t camera_sample = 4u << 20;

/**
 * A batch's rows to their nodes (their places in `rows`): open addressing with linear probing in
 * at least twice as many slots, one cache line read a lookup where a binary search over the
 * batch's rows reads many.
 */
class RowIndex
{
public:
  explicit RowIndex(const std::vector<pcl_ribbons::index_t>& rows)
  {
    std::size_t size = 16;
    while (size < 2 * rows.size())
      size <<= 1;
    mask_ = size - 1;
    slots_.assign(size, Slot{ none, none });
    for (std::size_t i = 0; i < rows.size(); ++i) {
      std::size_t s = slotOf(rows[i]);
      while (slots_[s].row != none)
        s = (s + 1) & mask_;
      slots_[s] = { rows[i], static_cast<pcl_ribbons::index_t>(i) };
    }
  }

  /** The node of `row`, or -1 where the batch does not hold it. */
  pcl_ribbons::index_t find(pcl_ribbons::index_t row) const
  {
    for (std::size_t s = slotOf(row);; s = (s + 1) & mask_) {
      if (slots_[s].row == row)
        return slots_[s].node;
      if (slots_[s].row == none)
        return none;
    }
  }

private:
  static constexpr pcl_ribbons::index_t none = -1;
  struct Slot
  {
    pcl_ribbons::index_t row, node;
  };
  std::size_t slotOf(pcl_ribbons::index_t row) const
  {
    return static_cast<std::size_t>((static_cast<std::uint64_t>(static_cast<std::uint32_t>(row)) *
                                     0x9E3779B97F4A7C15ull) >>
                                    32) &
           mask_;
  }
  std::size_t mask_ = 0;
  std::vector<Slot> slots_;
};

/**
 * `rows` (row numbers, not negative) sorted and made unique: a least-significant-digit radix sort
 * in three passes of 11 bits, as a batch sorts millions of rows serially.
 */
void
sortUniqueRows(std::vector<pcl_ribbons::index_t>& rows)
{
  std::vector<pcl_ribbons::index_t> other(rows.size());
  for (int shift = 0; shift < 33; shift += 11) {
    std::vector<std::size_t> start((1u << 11) + 1, 0);
    for (const pcl_ribbons::index_t r : rows)
      ++start[((static_cast<std::uint32_t>(r) >> shift) & 2047u) + 1];
    for (std::size_t d = 1; d < start.size(); ++d)
      start[d] += start[d - 1];
    for (const pcl_ribbons::index_t r : rows)
      other[start[(static_cast<std::uint32_t>(r) >> shift) & 2047u]++] = r;
    rows.swap(other);
  }
  rows.erase(std::unique(rows.begin(), rows.end()), rows.end());
}

} // namespace

struct TiledPicture::Impl
{
  TiledPictureOptions o;
  std::vector<pcl_ribbons::RibbonDirection> drawn; ///< the sets drawn, u before v

  int fd = -1; ///< the rows' frames, in row order (unlinked: it goes with the process)
  std::uint64_t rows = 0, rows_in = 0;
  const pcl_ribbons::FrameRow* map = nullptr;
  std::size_t map_bytes = 0;

  std::uint64_t stride = 1;        ///< every stride-th row is in `sample`
  pcl_ribbons::RibbonGraph sample; ///< valid rows' positions, for fittedCamera
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f hi = -lo;
  float max_scale = 0.f;

  bool ready = false;
  double seconds = 0.0; ///< in prepare and drawBatch: the drawing's own time
  pcl_ribbons::Camera camera;
  CameraChoice choice;
  std::unique_ptr<pcl_ribbons::PictureInParts> canvas;
  std::unique_ptr<pcl_ribbons::SvgInParts> svg;
  std::unique_ptr<Scratch> svg_strips;    ///< each batch's ink strips: keepStrips' layout
  std::vector<std::uint64_t> svg_batches; ///< where each batch's strips start in it
  pcl_ribbons::StrokeGeometry geometry;   ///< keeps the thinning's claims from batch to batch

  // The batch: its ribbons back to back, with their directions.
  std::vector<pcl_ribbons::index_t> pending;
  std::vector<std::size_t> offsets{ 0 };
  std::vector<pcl_ribbons::RibbonDirection> directions;

  ~Impl()
  {
    if (map)
      ::munmap(const_cast<pcl_ribbons::FrameRow*>(map), map_bytes);
    if (fd >= 0)
      ::close(fd);
  }

  void prepare();
  void drawBatch();
  void keepStrips(const pcl_ribbons::StripMesh& ink);
};

TiledPicture::TiledPicture(const TiledPictureOptions& options)
  : impl_(std::make_unique<Impl>())
{
  Impl& m = *impl_;
  m.o = options;
  using pcl_ribbons::RibbonDirection;
  // As one piece draws (Ribbons::drawn): hatching one set, v where there is one; else every set.
  if (m.o.style.style == pcl_ribbons::StrokeStyle::hatching)
    m.drawn = { m.o.want_v ? RibbonDirection::v : RibbonDirection::u };
  else {
    if (m.o.want_u)
      m.drawn.push_back(RibbonDirection::u);
    if (m.o.want_v)
      m.drawn.push_back(RibbonDirection::v);
  }
}

TiledPicture::~TiledPicture() = default;

void
TiledPicture::begin(std::uint64_t rows)
{
  Impl& m = *impl_;
  m.rows = rows;
  m.stride = std::max<std::uint64_t>(1, (rows + camera_sample - 1) / camera_sample);
  std::string name = m.o.work_dir + "/.pcl_ribbons_frames_XXXXXX";
  m.fd = ::mkstemp(name.data());
  if (m.fd < 0)
    throw pcl_ribbons::RibbonFileError("cannot make a scratch file for the picture in " +
                                       m.o.work_dir + ": " + std::strerror(errno) + ".");
  ::unlink(name.c_str());
}

void
TiledPicture::frames(const pcl_ribbons::FrameRow* f, std::size_t n)
{
  Impl& m = *impl_;
  const char* bytes = reinterpret_cast<const char*>(f);
  std::size_t left = n * sizeof(pcl_ribbons::FrameRow);
  while (left > 0) {
    const ssize_t w = ::write(m.fd, bytes, left);
    if (w < 0 && errno == EINTR)
      continue;
    if (w <= 0)
      throw pcl_ribbons::RibbonFileError("cannot keep the picture's frames in " + m.o.work_dir +
                                         ": " + std::strerror(w < 0 ? errno : ENOSPC) + ".");
    bytes += w;
    left -= static_cast<std::size_t>(w);
  }
  for (std::size_t i = 0; i < n; ++i, ++m.rows_in) {
    if (!f[i].valid)
      continue;
    const Eigen::Vector3f p(f[i].x, f[i].y, f[i].z);
    m.lo = m.lo.cwiseMin(p);
    m.hi = m.hi.cwiseMax(p);
    m.max_scale = std::max(m.max_scale, f[i].scale);
    if (m.rows_in % m.stride == 0) {
      m.sample.xyz.push_back(p);
      m.sample.valid.push_back(1);
    }
  }
}

/** Once every row is in: the scratch file mapped, the camera fitted, the picture begun. */
void
TiledPicture::Impl::prepare()
{
  const auto t0 = std::chrono::steady_clock::now();
  ready = true;
  map_bytes = static_cast<std::size_t>(rows) * sizeof(pcl_ribbons::FrameRow);
  if (map_bytes > 0) {
    void* p = ::mmap(nullptr, map_bytes, PROT_READ, MAP_SHARED, fd, 0);
    if (p == MAP_FAILED)
      throw pcl_ribbons::RibbonFileError("cannot read back the picture's frames from " +
                                         o.work_dir + ": " + std::strerror(errno) + ".");
    map = static_cast<const pcl_ribbons::FrameRow*>(p);
  }
  camera = fittedCamera(
    sample, o.camera, static_cast<float>(o.width) / static_cast<float>(o.height), &choice);
  camera.width_px = o.width;
  camera.height_px = o.height;
  o.style = drawnStyle(o.style, o.lines, choice);
  sample = pcl_ribbons::RibbonGraph();
  // Every part is drawn within the depth of the cloud's box, grown by what strokes reach beyond
  // their points (a few H_p): the same range for all, so that their depths compare.
  const Eigen::Vector3f grow =
    Eigen::Vector3f::Constant(0.02f * (hi - lo).norm() + 8.f * max_scale + 1e-6f);
  const Eigen::Vector3f a = lo - grow, b = hi + grow;
  const Eigen::Vector3f dir = (camera.focal - camera.eye).normalized();
  float near = std::numeric_limits<float>::max(), far = 0.f;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3f corner(
      (c & 1) ? b.x() : a.x(), (c & 2) ? b.y() : a.y(), (c & 4) ? b.z() : a.z());
    const float depth = (corner - camera.eye).dot(dir);
    near = std::min(near, depth);
    far = std::max(far, depth);
  }
  if (!(far > 0.f))
    far = 1.f;
  pcl_ribbons::RenderOptions ro;
  ro.width = o.width;
  ro.height = o.height;
  ro.lit = o.style.style == pcl_ribbons::StrokeStyle::shaded;
  if (o.png)
    canvas = std::make_unique<pcl_ribbons::PictureInParts>(camera, ro, near, far);
  if (o.svg) {
    pcl_ribbons::SvgOptions so;
    so.width = o.width;
    so.height = o.height;
    svg = std::make_unique<pcl_ribbons::SvgInParts>(camera, o.style, so);
    svg_strips = std::make_unique<Scratch>(o.work_dir, "the SVG's strokes");
  }
  seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/** A batch's ink strips at the end of the SVG's scratch file: counts, offsets, positions. */
void
TiledPicture::Impl::keepStrips(const pcl_ribbons::StripMesh& ink)
{
  svg_batches.push_back(svg_strips->size());
  const std::uint64_t counts[2] = { ink.offsets.size(), ink.positions.size() };
  svg_strips->append(counts, sizeof counts);
  svg_strips->append(ink.offsets.data(), ink.offsets.size() * sizeof(std::uint32_t));
  if (!ink.positions.empty())
    svg_strips->append(ink.positions.data(), ink.positions.size() * sizeof(Eigen::Vector3f));
}

/**
 * The batch's ribbons as a graph of their points and, around them, the points they link to (what
 * a stroke's extended ends and widths read), drawn into the picture.
 */
void
TiledPicture::Impl::drawBatch()
{
  if (pending.empty())
    return;
  const auto t0 = std::chrono::steady_clock::now();
  using pcl_ribbons::index_t;
  // The scratch file is read in row order, and what was read is given back as the reading goes
  // on, so that a batch keeps few of its pages however its rows lie in the file.
  std::vector<index_t> nodes_rows = pending;
  sortUniqueRows(nodes_rows);
  const std::size_t ribbon_rows = nodes_rows.size();
  PageRelease release{ map, map_bytes };
  for (std::size_t i = 0; i < ribbon_rows; ++i) {
    const pcl_ribbons::FrameRow& f = map[nodes_rows[i]];
    nodes_rows.insert(nodes_rows.end(), { f.left, f.right, f.up, f.down });
    release.upTo(nodes_rows[i]);
  }
  release.all();
  sortUniqueRows(nodes_rows);
  const RowIndex index(nodes_rows);
  const auto nodeOf = [&](index_t row) { return index.find(row); };
  auto graph = std::make_shared<pcl_ribbons::RibbonGraph>();
  pcl_ribbons::RibbonGraph& g = *graph;
  const std::size_t n = nodes_rows.size();
  g.resizeIdentity(n);
  for (std::size_t i = 0; i < n; ++i) {
    const pcl_ribbons::FrameRow& f = map[nodes_rows[i]];
    nodeFromRow(g, i, f);
    const auto link = [&](index_t row) {
      const index_t k = nodeOf(row);
      return k == index_t(-1) ? static_cast<index_t>(i) : k; // beyond the halo: no link
    };
    g.left[i] = link(f.left);
    g.right[i] = link(f.right);
    g.up[i] = link(f.up);
    g.down[i] = link(f.down);
    release.upTo(nodes_rows[i]);
  }
  release.all();
  std::vector<std::shared_ptr<const pcl_ribbons::RibbonSet>> sets;
  std::vector<index_t> ribbon;
  for (const pcl_ribbons::RibbonDirection d : drawn) {
    auto set = std::make_shared<pcl_ribbons::RibbonSet>();
    set->reset(d, n);
    for (std::size_t k = 0; k + 1 < offsets.size(); ++k) {
      if (directions[k] != d)
        continue;
      ribbon.clear();
      for (std::size_t j = offsets[k]; j < offsets[k + 1]; ++j)
        ribbon.push_back(nodeOf(pending[j]));
      set->append(ribbon.data(), ribbon.size());
    }
    sets.push_back(std::move(set));
  }
  const pcl_ribbons::StrokeSource source(graph, sets, o.threads);
  pcl_ribbons::buildMoreStrokes(source, camera, o.style, geometry, o.threads);
  const Eigen::Vector3f ink = o.style.style == pcl_ribbons::StrokeStyle::shaded
                                ? Eigen::Vector3f(0.55f, 0.6f, 0.7f)
                                : Eigen::Vector3f::Zero();
  if (canvas)
    canvas->draw({ { &geometry, ink } });
  if (svg) {
    svg->occlude(geometry.occluders);
    keepStrips(geometry.shaded);
  }
  geometry.shaded.clear();
  geometry.occluders.clear();
  pending.clear();
  offsets.assign(1, 0);
  directions.clear();
  seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void
TiledPicture::ribbon(pcl_ribbons::RibbonDirection direction,
                     const pcl_ribbons::index_t* rows,
                     std::size_t count)
{
  Impl& m = *impl_;
  if (!m.ready)
    m.prepare();
  if (std::find(m.drawn.begin(), m.drawn.end(), direction) == m.drawn.end() || count == 0)
    return;
  m.pending.insert(m.pending.end(), rows, rows + count);
  m.offsets.push_back(m.pending.size());
  m.directions.push_back(direction);
  if (m.pending.size() >= m.o.batch_points)
    m.drawBatch();
}

void
TiledPicture::finish()
{
  Impl& m = *impl_;
  if (!m.ready)
    m.prepare();
  m.drawBatch();
}

const pcl_ribbons::Image&
TiledPicture::image() const
{
  return impl_->canvas->image();
}

void
TiledPicture::writeSvg(const std::string& path)
{
  Impl& m = *impl_;
  pcl_ribbons::AtomicFile out(path);
  out.write(m.svg->head());
  pcl_ribbons::StripMesh ink;
  for (const std::uint64_t at : m.svg_batches) {
    std::uint64_t counts[2];
    m.svg_strips->readAt(at, counts, sizeof counts);
    ink.offsets.resize(static_cast<std::size_t>(counts[0]));
    ink.positions.resize(static_cast<std::size_t>(counts[1]));
    const std::uint64_t positions_at = at + sizeof counts + counts[0] * sizeof(std::uint32_t);
    m.svg_strips->readAt(
      at + sizeof counts, ink.offsets.data(), ink.offsets.size() * sizeof(std::uint32_t));
    m.svg_strips->readAt(
      positions_at, ink.positions.data(), ink.positions.size() * sizeof(Eigen::Vector3f));
    out.write(m.svg->paths(ink));
  }
  out.write(pcl_ribbons::SvgInParts::tail());
  out.commit();
}

const pcl_ribbons::Camera&
TiledPicture::camera() const
{
  return impl_->camera;
}

const CameraChoice&
TiledPicture::cameraChoice() const
{
  return impl_->choice;
}

bool
TiledPicture::contours() const
{
  return impl_->o.style.contours;
}

double
TiledPicture::seconds() const
{
  return impl_->seconds;
}

DepthSpan
TiledPicture::depthSpan() const
{
  const Impl& m = *impl_;
  DepthSpan span;
  for (std::uint64_t r = 0; r < m.rows && m.map; ++r) {
    const pcl_ribbons::FrameRow& f = m.map[r];
    if (f.valid)
      span.add(m.camera, Eigen::Vector3f(f.x, f.y, f.z));
  }
  return span;
}

} // namespace ribbons_app
