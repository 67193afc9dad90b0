/**
 * \file stroke_geometry.h
 * \brief Ribbons as strokes (§4, §5.1, §5.2): triangle-strip geometry for a camera, pure C++.
 *
 * Nothing here needs VTK or a display: the renderer (ribbon_render.h) only copies these arrays.
 */
#pragma once

#include <algorithm>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include <pcl_ribbons/ribbon_graph.h>

namespace pcl_ribbons {

namespace detail {
struct StrokeLayout;
} // namespace detail

/** \brief A camera: eye, focal point, view-up and projection (as VTK's vtkCamera). */
struct PCL_RIBBONS_EXPORT Camera
{
  Eigen::Vector3f eye{ 0.f, 0.f, 1.f };
  Eigen::Vector3f focal{ 0.f, 0.f, 0.f };
  Eigen::Vector3f up{ 0.f, 1.f, 0.f };
  bool orthographic = false;
  float view_angle_deg = 30.f; ///< vertical field of view (perspective)
  float parallel_scale = 1.f;  ///< half the visible height (orthographic)
  /**
   * The picture's size in pixels, what StrokeParams::spacing is measured in (0: unknown, and
   * every ribbon is drawn whatever the spacing).
   */
  int width_px = 0;
  int height_px = 0;

  /** \brief The direction from the eye towards p (normalised). */
  Eigen::Vector3f viewDirection(const Eigen::Vector3f& p) const
  {
    // Inline: the stroke builder asks it for every point of every view.
    const Eigen::Vector3f d =
      orthographic ? Eigen::Vector3f(focal - eye) : Eigen::Vector3f(p - eye);
    return d.normalized();
  }

  /**
   * \brief A camera that frames a bounding sphere: looking at its centre from `azimuth_deg`
   * about +y (0 = from +z) and `elevation_deg` above the x-z plane, at `distance` (0 = just far
   * enough to see the whole sphere).
   */
  static Camera fit(const Eigen::Vector3f& centre,
                    float radius,
                    float azimuth_deg = 0.f,
                    float elevation_deg = 0.f,
                    float distance = 0.f);

  /**
   * \brief A camera that frames `points` tightly: looking at the centre of their box from
   * `azimuth_deg` and `elevation_deg` (as fit()), as close as it can be with every point inside
   * `fill` of the picture on its limiting side, for a picture of `aspect` = width / height.
   */
  static Camera fitPoints(const std::vector<Eigen::Vector3f>& points,
                          float azimuth_deg = 0.f,
                          float elevation_deg = 0.f,
                          float aspect = 1.f,
                          float fill = 0.9f);
};

/** \brief Maps world points to pixels and depth, exactly as VTK's camera does. */
class PCL_RIBBONS_EXPORT Projection
{
public:
  Projection(const Camera& camera, int width, int height);
  /** \brief Pixel coordinates (x right, y down) and depth along the view axis. */
  Eigen::Vector3f operator()(const Eigen::Vector3f& p) const
  {
    const Eigen::Vector3f v = rotation_ * (p - eye_);
    const float depth = -v.z();
    const float scale = orthographic_ ? ortho_px_ : focal_px_ / depth;
    return Eigen::Vector3f(cx_ + v.x() * scale, cy_ - v.y() * scale, depth);
  }
  /** \brief Pixels per world unit at a depth. */
  float pixelsPerUnit(float depth) const { return orthographic_ ? ortho_px_ : focal_px_ / depth; }
  /**
   * \brief operator()(p), then pixelsPerUnit at its depth (1 behind the eye), in one go: the
   * same values, one division.
   */
  Eigen::Vector4f withScale(const Eigen::Vector3f& p) const
  {
    const Eigen::Vector3f v = rotation_ * (p - eye_);
    const float depth = -v.z();
    const float scale = orthographic_ ? ortho_px_ : focal_px_ / depth;
    return Eigen::Vector4f(
      cx_ + v.x() * scale, cy_ - v.y() * scale, depth, depth > 0.f ? scale : 1.f);
  }
  /**
   * \brief The pixel rectangle (x0, y0, x1, y1) that holds the projection of every point of the
   * box [lo, hi]; false where part of the box may lie behind the eye.
   */
  bool screenBoxOf(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, Eigen::Vector4f& box) const
  {
    // The box in view space, grown to be axis-aligned there; x / depth is monotone in each.
    const Eigen::Vector3f c = rotation_ * (0.5f * (lo + hi) - eye_);
    const Eigen::Vector3f e = rotation_.cwiseAbs() * (0.5f * (hi - lo));
    const float d0 = -c.z() - e.z(), d1 = -c.z() + e.z();
    if (!(d0 > 0.f))
      return false;
    const float xa = c.x() - e.x(), xb = c.x() + e.x(), ya = c.y() - e.y(), yb = c.y() + e.y();
    if (orthographic_) {
      box << cx_ + xa * ortho_px_, cy_ - yb * ortho_px_, cx_ + xb * ortho_px_, cy_ - ya * ortho_px_;
      return true;
    }
    const float s0 = focal_px_ / d0, s1 = focal_px_ / d1;
    box << cx_ + std::min(xa * s0, xa * s1), cy_ - std::max(yb * s0, yb * s1),
      cx_ + std::max(xb * s0, xb * s1), cy_ - std::min(ya * s0, ya * s1);
    return true;
  }

  /** \brief Its parts, for projecting many points at once with the same operations. */
  const Eigen::Matrix3f& rotation() const { return rotation_; }
  const Eigen::Vector3f& eye() const { return eye_; }
  bool orthographic() const { return orthographic_; }
  float focalPx() const { return focal_px_; }
  float orthoPx() const { return ortho_px_; }
  Eigen::Vector2f centre() const { return Eigen::Vector2f(cx_, cy_); }

private:
  Eigen::Matrix3f rotation_;
  Eigen::Vector3f eye_;
  bool orthographic_;
  float focal_px_;
  float ortho_px_;
  float cx_, cy_;
};

/** \brief The drawing styles of the paper. */
enum class StrokeStyle : std::uint8_t {
  shaded,         ///< Fig. 6: constant width, lit
  hatching,       ///< §5.1: width Wmax (1 - |cos theta| - tau), one set
  cross_hatching, ///< §5.1: hatching of the u- and the v-ribbons together
  silhouette      ///< §5.2: the shaded quad turned to lie along the normal
};

/** \brief Style parameters; widths are in units of the local scale H_p, so they fit any cloud. */
struct StrokeParams
{
  StrokeStyle style = StrokeStyle::hatching;
  float wmax = 0.6f;   ///< the maximum stroke width, times H_p
  float tau = 0.1f;    ///< the threshold of the width formula (0 <= tau < 1)
  float offset = 0.2f; ///< d: the shaded quads lie at +-d * H_p along the normal
  /**
   * The occluder is (wmax + extra) * H_p wide, on the surface; for silhouettes, whose fins stand
   * along the normal, extra * H_p (chosen as measured against the mesh's true outline:
   * docs/tuning.md).
   */
  float occluder_extra = 1.6f;
  /**
   * The occluder lies this many H_p behind the surface, along the view: it hides what lies
   * behind the surface, not the ink of the next ribbon over where the points are a little uneven
   * in depth (on the surface, 0, it cuts strokes into specks and leaves holes in shaded pictures
   * of noisy scans: docs/design.md "Strokes"; chosen as measured: docs/tuning.md). Silhouette
   * occluders stay on the surface.
   */
  float occluder_depth = 0.5f;
  bool extend_ends = true; ///< extend each ribbon one step along next_LR / next_UD
  /**
   * Silhouettes: an edge of the data (a point missing links on one side, such as a scan's rim)
   * is an occluding contour, and drawn, where its outward tangent points away from the eye:
   * cosine with the view direction above this (1 turns edges off). An edge on a surface that
   * faces the eye (the data just ends there) is not drawn.
   */
  float boundary_tilt = 0.2f;
  /** The width of an edge's outline, as a share of the widest silhouette stroke (lighter). */
  float boundary_width = 0.75f;
  /**
   * Silhouettes as contour lines instead of the paper's fins: lines through the points between
   * samples where n.v changes sign along the links (interpolated, as mesh line drawings do on
   * edges), chained into polylines, and along the data's edges that are outlines (boundary_tilt),
   * all `contour_px` pixels wide on screen whatever H_p (the pen's width where `pen` > 0). No
   * line crosses a link that spans a depth jump. docs/design.md "Contour lines".
   */
  bool contours = false;
  /** The contour lines' width in pixels (used where the camera knows its picture's size). */
  float contour_px = 1.5f;
  bool one_sided_when_oriented = true; ///< oriented normals: one shaded strip instead of two
  /**
   * Unoriented normals: one shaded strip, on the eye's side of the surface at each point (the
   * strokes are rebuilt per camera anyway); false: the paper's two strips at +-d, of which the
   * occluder hides the one behind only when it lies on the surface (occluder_depth 0).
   */
  bool eye_side_strip = true;
  /**
   * Stroke density in screen space: where > 0 and the camera knows its picture's size, drawn
   * strokes keep about this many pixels apart whatever the point density. Across ribbons, the
   * longest ribbons are drawn first and a point is left out where another ribbon of its set
   * already passes within `spacing` on screen at about its depth (evenly spaced streamlines,
   * Jobard and Lefer 1997); along them, each drawn run is reverse-subdivided (§5.3) until its
   * segments are about `spacing` long on screen. Widths then scale with the larger of H_p and
   * the spacing's size in the world at that point, so the tone does not depend on the density.
   * 0 draws every ribbon, as the paper does. docs/design.md "Stroke density".
   */
  float spacing = 0.f;
  /**
   * The pen: where > 0 and the camera knows its picture's size, the widest stroke (the width at
   * cos theta = 0, Wmax (1 - tau) times the stroke's scale) is at most this many pixels on
   * screen, and the paper's rule sets each stroke's share of it; so a sparse cloud, whose H_p
   * is many pixels, is drawn with the pen of a dense one. Shaded strips, which must cover the
   * surface, are not capped. 0: no cap (widths follow H_p, or the spacing). docs/design.md
   * "One pen".
   */
  float pen = 0.f;
  /**
   * Hatching by a light fixed to the camera: its direction, in degrees right of and above the
   * eye. Widths are then Wmax (1 - max(0, n.l) - tau) H_p, n the normal turned towards the eye,
   * l towards the light: what faces the light is left light. 0, 0 (the light at the eye) is the
   * paper's rule, |n.v|. Hatching and cross-hatching only.
   */
  float light_azimuth_deg = 0.f;
  float light_elevation_deg = 0.f;

  /** Whether the light is not at the eye. */
  bool lit() const { return light_azimuth_deg != 0.f || light_elevation_deg != 0.f; }
};

/**
 * \brief Triangle strips: strip i uses vertices [offsets[i], offsets[i+1]); every two vertices
 * are the two corners of one ribbon point, so a strip of m points has 2m vertices.
 */
struct PCL_RIBBONS_EXPORT StripMesh
{
  std::vector<Eigen::Vector3f> positions;
  std::vector<Eigen::Vector3f> normals; ///< unit, facing the camera (empty for occluders)
  std::vector<std::uint32_t> offsets{ 0 };

  std::size_t strips() const { return offsets.size() - 1; }
  void clear();
};

namespace detail {

struct StrokeScratch;

/**
 * \brief Internal: buildStrokes()' working buffers (widths, screen points, the runs and claim
 * grids of the thinning), kept for the next build into the same StrokeGeometry, so that a redraw
 * neither allocates nor has the kernel clear fresh pages. Never shared: a copy starts without.
 */
class PCL_RIBBONS_EXPORT StrokeScratchHolder
{
public:
  StrokeScratchHolder() noexcept;
  ~StrokeScratchHolder();
  StrokeScratchHolder(const StrokeScratchHolder&) noexcept;
  StrokeScratchHolder& operator=(const StrokeScratchHolder&) noexcept;
  StrokeScratchHolder(StrokeScratchHolder&&) noexcept;
  StrokeScratchHolder& operator=(StrokeScratchHolder&&) noexcept;

  /** The buffers, made on first use. */
  StrokeScratch& get();
  /** Frees them (the next build makes them again). */
  void release() noexcept;

private:
  std::unique_ptr<StrokeScratch> scratch_;
};

} // namespace detail

/**
 * \brief What a camera sees: ink strips (shaded) and paper-coloured occluder strips. Keep one
 * between redraws: buildStrokes() reuses its buffers.
 */
struct StrokeGeometry
{
  StripMesh shaded;
  StripMesh occluders;
  /** Internal: buildStrokes()' working buffers, kept for the next build (release() frees them). */
  detail::StrokeScratchHolder scratch;
};

/**
 * \brief What strokes are drawn from: a graph and one or two ribbon sets over it (shared, never
 * copied), with what does not depend on the camera (each ribbon with its ends extended, the
 * vector across it) worked out once, so that a rebuild for a new camera only reads it.
 */
class PCL_RIBBONS_EXPORT StrokeSource
{
public:
  StrokeSource();
  /**
   * \brief Strokes of `sets` (one, or two for cross-hatching) over `graph`. Throws
   * InvalidInputError (errors.h) for a missing graph or a set grown on another graph.
   */
  StrokeSource(std::shared_ptr<const RibbonGraph> graph,
               std::vector<std::shared_ptr<const RibbonSet>> sets,
               thread_count threads = 0);
  ~StrokeSource();
  StrokeSource(const StrokeSource&);
  StrokeSource& operator=(const StrokeSource&);
  StrokeSource(StrokeSource&&) noexcept;
  StrokeSource& operator=(StrokeSource&&) noexcept;

  const RibbonGraph& graph() const { return *graph_; }
  const std::vector<std::shared_ptr<const RibbonSet>>& sets() const { return sets_; }
  /** \brief Ribbons of all sets. */
  std::size_t ribbons() const;
  /** \brief Internal: the camera-independent layout with extended ends. */
  const detail::StrokeLayout& layout() const { return *layout_; }

private:
  std::shared_ptr<const RibbonGraph> graph_;
  std::vector<std::shared_ptr<const RibbonSet>> sets_;
  std::shared_ptr<const detail::StrokeLayout> layout_;
};

/**
 * \brief The stroke width at p for a view direction: `Wmax (1 - |cos theta| - tau) H_p` for
 * hatching and silhouettes, `Wmax H_p` for shaded strokes; <= 0 means p draws nothing.
 */
PCL_RIBBONS_EXPORT float strokeWidth(const StrokeParams& style,
                                     const Eigen::Vector3f& normal,
                                     const Eigen::Vector3f& view_direction,
                                     float scale);

/**
 * \brief The pen of strokes `style.spacing` pixels apart (StrokeParams::pen): the widest stroke
 * that spacing gives a dense cloud, Wmax (1 - tau) times the spacing's scale (the stroke gap of
 * "Stroke density" in docs/design.md). 0 without a spacing.
 */
PCL_RIBBONS_EXPORT float spacingPen(const StrokeParams& style);

/**
 * \brief Builds the strips for a camera into `out` (its buffers are reused, so rebuilding for a
 * new camera allocates nothing once warm). Runs in parallel over ribbons; same result for any
 * thread count.
 */
PCL_RIBBONS_EXPORT void buildStrokes(const StrokeSource& source,
                                     const Camera& camera,
                                     const StrokeParams& style,
                                     StrokeGeometry& out,
                                     thread_count threads = 0);

/**
 * \brief buildStrokes() for the next part of a picture drawn in parts (a cloud too large for
 * memory, drawn ribbons a batch at a time): `out` takes this part's strips, and with a spacing its
 * strokes keep apart from those of every part built into `out` since its last buildStrokes() (the
 * claims of the thinning are kept; a part's own ribbons are thinned longest first, as one piece's).
 * The camera and style must be the same for every part.
 */
PCL_RIBBONS_EXPORT void buildMoreStrokes(const StrokeSource& source,
                                         const Camera& camera,
                                         const StrokeParams& style,
                                         StrokeGeometry& out,
                                         thread_count threads = 0);

/** \brief One stroke as a polyline: graph nodes in order, with their widths (world units). */
struct StrokePolyline
{
  std::vector<index_t> points;
  std::vector<float> widths;
};

/**
 * \brief The centre lines of the shaded strips buildStrokes() makes with `spacing` 0 (one per
 * run of points with W > 0, ends extended as set), on the surface itself, as graph nodes: every
 * ribbon, whatever StrokeParams::spacing says (thinned strokes are no longer graph nodes).
 * Silhouettes are the fins' centre lines even with StrokeParams::contours: contour lines run
 * between the nodes, so they exist only as buildStrokes()' strips.
 */
PCL_RIBBONS_EXPORT std::vector<StrokePolyline> strokePolylines(const StrokeSource& source,
                                                               const Camera& camera,
                                                               const StrokeParams& style);

} // namespace pcl_ribbons
