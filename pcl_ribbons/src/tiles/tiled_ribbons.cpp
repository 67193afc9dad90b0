// computeTiledRibbons (docs/design.md, "Tiles"): one TiledRun, and the interfaces' destructors.
#include <pcl_ribbons/tiled_ribbons.h>

#include "tiled_run.h"

namespace pcl_ribbons {

PointSource::~PointSource() = default;
TiledRibbonWriter::~TiledRibbonWriter() = default;
TileExchange::~TileExchange() = default;

TiledResult
computeTiledRibbons(PointSource& source, const TiledParams& params, TiledRibbonWriter& writer)
{
  if (params.remove_outliers > 0.0)
    return tiles::runWithoutOutliers(source, params, writer);
  return tiles::TiledRun(source, params, writer).run();
}

} // namespace pcl_ribbons
