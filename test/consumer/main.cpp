// Links against the installed pcl_ribbons and checks known answers: a planar grid's frames, its
// ribbons, and (with the render component) a stroke geometry turned into VTK polydata.
#include <cmath>
#include <cstdio>

#include <pcl_ribbons/ribbon_estimation.h>
#include <pcl_ribbons/ribbon_linker.h>
#include <pcl_ribbons/stroke_geometry.h>
#ifdef WITH_RENDER
#include <pcl_ribbons/ribbon_render.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>
#endif

int
main()
{
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (int j = 0; j < 12; ++j)
    for (int i = 0; i < 12; ++i)
      cloud->push_back(pcl::PointXYZ(0.1f * i, 0.17f * j, 0.f));
  pcl_ribbons::RibbonEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  pcl::PointCloud<pcl_ribbons::RibbonFrame> frames;
  est.compute(frames);
  const auto& f = frames[6 * 12 + 6];
  pcl_ribbons::RibbonLinker linker;
  linker.setInputGraph(est.getGraph());
  const pcl_ribbons::RibbonSet u = linker.compute(pcl_ribbons::RibbonDirection::u);
  bool ok = frames.size() == cloud->size() && f.valid &&
            std::abs(std::abs(f.normal_z) - 1.f) < 1e-5f && u.points.size() == cloud->size();
#ifdef WITH_RENDER
  const pcl_ribbons::StrokeSource source(est.getGraph(),
                                         { std::make_shared<const pcl_ribbons::RibbonSet>(u) });
  pcl_ribbons::StrokeGeometry g;
  pcl_ribbons::buildStrokes(
    source, pcl_ribbons::Camera::fit(Eigen::Vector3f(0.55f, 0.9f, 0.f), 1.f), {}, g);
  ok = ok && pcl_ribbons::toPolyData(g.occluders)->GetNumberOfPoints() > 0;
#endif
  std::printf("consumer: %zu frames, centre normal z %.6f, %zu ribbons: %s\n",
              frames.size(),
              f.normal_z,
              u.size(),
              ok ? "ok" : "WRONG");
  return ok ? 0 : 1;
}
