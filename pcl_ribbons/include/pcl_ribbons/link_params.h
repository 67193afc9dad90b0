/**
 * \file link_params.h
 * \brief The parameters of frame alignment and connectivity (§3.1.2, §3.1.3 of the paper).
 */
#pragma once

#include <cstdint>

#include <pcl_ribbons/types.h>

namespace pcl_ribbons {

/** \brief Which neighbour of a half-line becomes Left/Right (Up/Down). */
enum class LinkRule : std::uint8_t {
  /** The paper (§3.1.3): the smallest projection onto the line on that side. */
  paper_projection,
  /**
   * Among the paper's candidates on that side, the one with the least |d|^2 + w * lateral^2
   * (lateral: the offset from the line; w: LinkParams::lateral_weight): the nearest point,
   * with a pull towards the line so that ribbons zigzag less.
   */
  nearest_in_cone
};

/** \brief Parameters of frame alignment and connectivity. */
struct LinkParams
{
  /**
   * Candidates for the links are the neighbours within this multiple of H_p (the paper: 1). 2.5
   * reaches to about the 32nd neighbour, the end of the default wide neighbourhood
   * (docs/design.md, "The wide neighbourhood"); chosen as measured: docs/tuning.md.
   */
  float link_radius_factor = 2.5f;
  LinkRule rule = LinkRule::nearest_in_cone;
  /**
   * The w of LinkRule::nearest_in_cone, in units where d and the lateral offset are lengths: 32
   * keeps u- and v-ribbons near perpendicular once the candidates reach far (docs/design.md, "The
   * wide neighbourhood"); chosen as measured: docs/tuning.md.
   */
  float lateral_weight = 32.0f;
  /**
   * After Alg. 1, make the links mutual where they can be: p's Right is q exactly when q's Left
   * is p (Up/Down alike), chosen point by point in spatial order, nearest first, among the
   * candidates that lie in the cones of both points. Where no mutual partner is left a point
   * keeps its one-sided link. Off is the paper's one-sided choice (docs/design.md, "Links").
   */
  bool mutual_links = true;
  /** Alg. 1 frame alignment; off leaves the raw PCA frames. */
  bool align = true;
  /**
   * Which neighbours Alg. 1 carries a frame to. 0: the paper's, h's Up, Down, Left and Right
   * computed from h's frame as h is reached (one serial pass). n > 0: h's n nearest; the frames
   * are then final before any link is made, and the links are made for all points in parallel
   * from them; 6 gives ribbons as long as the paper's choice, faster (docs/design.md, "Alg. 1");
   * chosen as measured: docs/tuning.md.
   */
  int alignment_neighbours = 6;
  /** Seed of the pseudo-random order in which Alg. 1 picks its start points. */
  std::uint64_t seed = 0x5eedULL;
};

} // namespace pcl_ribbons
