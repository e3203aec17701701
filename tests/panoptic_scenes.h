#pragma once
// Labelled analytic scenes through the Mapper, shared by the panoptic engine tests: ScanNet-20
// category ids, thing/stuff segments, and one call that renders a scene from a pose with a
// segment per primitive and integrates it.
#include <functional>
#include <map>
#include <vector>

#include "engine/mapper.h"
#include "synthetic.h"

namespace pvdb::testing::panoptic {

// pvdb::CategorySet::scannet20() ids.
constexpr int kWall = 1, kFloor = 2, kChair = 5, kSofa = 6, kTable = 7, kPicture = 11, kOther = 39;

inline Segment thing(int category) { return {category, true, 1.0f}; }
inline Segment stuff(int category) { return {category, false, 1.0f}; }

inline const Intrinsics kCamera = pvdb::testing::test_camera();  // 160 x 120, fx = fy = 144

inline MapperOptions panoptic_options() {
  MapperOptions o;
  o.voxel_size = 0.04;  // truncation 0.12
  o.with_color = false;
  return o;
}

// Segment i of a frame is labelled[i], shown on the pixels of labelled[i].primitive (-1: a
// segment without pixels, as a segmenter may list).
struct Labelled {
  int primitive;
  Segment segment;
};

// Renders `scene` from `pose` and integrates it with that segmentation; `edit` may repaint the
// segment index image given the primitive ids.
inline FrameStats integrate_labelled(
    Mapper& mapper, const std::vector<Primitive>& scene, const Eigen::Matrix4d& pose, int frame,
    const std::vector<Labelled>& labelled,
    const std::function<void(cv::Mat&, const cv::Mat&)>& edit = {}) {
  const auto r = pvdb::testing::render(scene, kCamera, pose);
  std::map<int, int> segment_of_primitive;
  std::vector<Segment> segments;
  for (std::size_t i = 0; i < labelled.size(); ++i) {
    if (labelled[i].primitive >= 0)
      segment_of_primitive[labelled[i].primitive] = static_cast<int>(i);
    segments.push_back(labelled[i].segment);
  }
  SegmentationFrame seg = pvdb::testing::segment_by_primitive(r, segment_of_primitive, segments);
  if (edit) edit(seg.segment_index, r.ids);
  FrameInput in;
  in.frame_number = frame;
  in.depth = r.depth;
  in.intrinsics = kCamera;
  in.camera_to_world = pose;
  in.segmentation = &seg;
  return mapper.integrate(in);
}

}  // namespace pvdb::testing::panoptic
