#pragma once
// A frame's panoptic segmentation, independent of the file format it came from: per pixel of an
// image (SegmentationFrame: a segment index per pixel and one record per segment; the readers of
// io/segmentation_reader.h return it on the depth grid with every index -1 or valid, and the
// Mapper treats any other index as void) or per point of a scan (PointSegmentation).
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

// Per-point labels of one scan, grouped into segments like the pixels of an image.
struct PointSegmentation {
  std::vector<std::int32_t> segment_of_point;  // -1 = void, else an index into `segments`
  std::vector<Segment> segments;
  std::vector<std::string> warnings;  // per-scan problems that made points void
};

}  // namespace pvdb
