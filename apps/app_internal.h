// Helpers the parts of ribbons_app_common share and the tools do not use.
#pragma once

#include <cstddef>
#include <string>

#include <pcl/PCLPointCloud2.h>

#include <pcl_ribbons/ribbon_graph.h>

namespace ribbons_app {

/** Seconds on the steady clock, for the stages' timings. */
double now();

/** The extension of `path`'s file name, with its dot, in lower case; "" if it has none. */
std::string lowerExtension(const std::string& path);

/** The field called `name`, or null. */
const pcl::PCLPointField* field(const pcl::PCLPointCloud2& c, const char* name);

bool hasField(const pcl::PCLPointCloud2& c, const char* name);

/** Field f of the point whose data start at byte `point`, as a double (exact for every type). */
double readAsDouble(const pcl::PCLPointCloud2& c, std::size_t point, const pcl::PCLPointField& f);

/** Rows with a frame: of a node with one (a point's later rows count, with its frame). */
std::size_t validRows(const pcl_ribbons::RibbonGraph& g);

} // namespace ribbons_app
