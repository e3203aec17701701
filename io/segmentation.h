#pragma once
// A frame's 2D panoptic segmentation, independent of the file format it came from: a segment
// index per pixel and one record per segment. The readers (io/segmentation_reader.h) return it on
// the depth grid with every index -1 or valid; the Mapper treats any other index as void.
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace pvdb {

struct Segment {
  int category_id = 0;  // id in the run's category set
  bool is_thing = true;
  float score = 1.0f;   // detector confidence (1 when the format has none)
};

struct SegmentationFrame {
  cv::Mat segment_index;          // CV_32S, -1 = void, else an index into `segments`
  std::vector<Segment> segments;
  std::vector<std::string> warnings;  // per-frame problems that made segments void
};

}  // namespace pvdb
