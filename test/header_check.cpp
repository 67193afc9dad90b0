// Compiled with Eigen's and this project's include directories only (no PCL, no Boost, no VTK):
// the stage headers must parse without them. A PCL include here fails the build.
#include <pcl_ribbons/ribbon_decimator.h>
#include <pcl_ribbons/ribbon_graph.h>
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/ribbon_statistics.h>
#include <pcl_ribbons/stroke_geometry.h>
#include <pcl_ribbons/svg_export.h>
#include <pcl_ribbons/types.h>
#include <pcl_ribbons/detail/stage_values.h>

#if defined(PCL_MAJOR_VERSION) || defined(BOOST_VERSION)
#error "a stage header pulled in PCL or Boost"
#endif

int
pcl_ribbons_header_check()
{
  return static_cast<int>(pcl_ribbons::RibbonGraph{}.size());
}
