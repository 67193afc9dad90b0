// computeTiledRibbons (docs/design.md, "Tiles"): one TiledRun, and the interfaces' destructors.
#include <pcl_ribbons/tiled_ribbons.h>

#include "tiled_run.h"

namespace pcl_ribbons {

PointSource::~PointSource() = default;
TiledRibbonWriter::~TiledRibbonWriter() = default;
TileExchange::~TileExchange() = default;

std::vector<char>
TileExchange::gatherOnFirst(const std::vector<char>& mine)
{
  std::vector<char> all = allGather(mine);
  return rank() == 0 ? all : std::vector<char>{};
}

TiledResult
computeTiledRibbons(PointSource& source, const TiledParams& params, TiledRibbonWriter& writer)
{
  if (params.remove_outliers > 0.0)
    return tiles::runWithoutOutliers(source, params, writer);
  return tiles::TiledRun(source, params, writer).run();
}

} // namespace pcl_ribbons
