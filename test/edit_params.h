// editParams: one estimation parameter changed in a line (tests and benchmarks).
#pragma once

#include <pcl_ribbons/estimation_params.h>

/** Changes an estimation's parameters in place: edit(p) on a copy of its EstimationParams. */
template<typename Estimation, typename Edit>
void
editParams(Estimation& est, Edit&& edit)
{
  pcl_ribbons::EstimationParams p = est.getParams();
  edit(p);
  est.setParams(p);
}
