// Python: Sequence (every RGB-D layout reconstruct reads, with its segmentation) and Frame;
// ScanSequence (a point-cloud sequence or a rig of them, io/point_rig.h) and Scan.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <memory>

#include "io/error.h"
#include "io/point_rig.h"
#include "io/segmentation_reader.h"
#include "io/sequence.h"
#include "python/arrays.h"
#include "python/bindings.h"

namespace pvdb::python {

namespace {
struct SequenceHandle {
  Sequence sequence;
  std::unique_ptr<SegmentationReader> segmentation;  // null: none
  bool with_color = true;
};

// One frame as Python sees it; images are numpy arrays over the reader's buffers.
struct FrameView {
  int number = 0;
  py::array depth;
  py::object color = py::none();
  Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
  std::string pose_status;
  py::object segmentation = py::none(), segments = py::none();
  std::vector<std::string> warnings;
};

FrameView frame_at(const SequenceHandle& self, py::ssize_t index) {
  const auto size = static_cast<py::ssize_t>(self.sequence.size());
  if (index < 0) index += size;
  if (index < 0 || index >= size) throw py::index_error("frame index out of range");
  FrameData data;
  SegmentationFrame seg;
  {
    py::gil_scoped_release unlocked;
    data = self.sequence.load(static_cast<std::size_t>(index), self.with_color);
    if (self.segmentation)
      seg = self.segmentation->read(data.number, self.sequence.depth_intrinsics(),
                                    self.sequence.color_intrinsics());
  }
  FrameView f;
  f.number = data.number;
  f.depth = mat_array(data.depth);
  if (!data.color.empty()) f.color = mat_array(data.color);
  f.pose = data.pose.camera_to_world;
  f.pose_status = to_string(data.pose.status);
  if (self.segmentation) {
    f.segmentation = segment_ids(seg);
    f.segments = segment_dicts(seg.segments);
    f.warnings = seg.warnings;
  }
  return f;
}

struct ScanSequenceHandle {
  PointRig rig;
  bool labels = false;
};

// One scan as Python sees it: points and per-point segment ids as numpy arrays.
struct ScanView {
  int number = 0;
  std::size_t sensor = 0;
  py::array points;
  Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
  std::string pose_status;
  py::object segmentation = py::none(), segments = py::none();
  std::vector<std::string> warnings;
  std::size_t non_finite = 0, out_of_range = 0;
};

ScanView scan_at(const ScanSequenceHandle& self, py::ssize_t index) {
  const auto size = static_cast<py::ssize_t>(self.rig.size());
  if (index < 0) index += size;
  if (index < 0 || index >= size) throw py::index_error("scan index out of range");
  PointFrameData data;
  {
    py::gil_scoped_release unlocked;
    data = self.rig.load(static_cast<std::size_t>(index), self.labels);
  }
  ScanView v;
  v.number = data.number;
  v.sensor = self.rig.sensor_of(static_cast<std::size_t>(index));
  const auto n = static_cast<py::ssize_t>(data.points.size());
  v.points = owned_array<float>(std::move(data.points), {n, 3});
  v.pose = data.pose.camera_to_world;
  v.pose_status = to_string(data.pose.status);
  v.non_finite = data.non_finite;
  v.out_of_range = data.out_of_range;
  if (self.labels) {
    const PointSegmentation& seg = data.segmentation;
    std::vector<std::int32_t> ids(seg.segment_of_point.size());
    for (std::size_t i = 0; i < ids.size(); ++i) ids[i] = seg.segment_of_point[i] + 1;
    v.segmentation = owned_array<std::int32_t>(
        std::move(ids), {static_cast<py::ssize_t>(seg.segment_of_point.size())});
    v.segments = segment_dicts(seg.segments);
    v.warnings = seg.warnings;
  }
  return v;
}
}  // namespace

void bind_sequence(py::module_& m) {
  py::class_<FrameView>(m, "Frame", "One posed RGB-D frame of a Sequence")
      .def_readonly("number", &FrameView::number, "The frame number in the file names")
      .def_readonly("depth", &FrameView::depth, "H x W float32 metres, 0 = invalid")
      .def_readonly("color", &FrameView::color, "H x W x 3 uint8 RGB on the depth grid, or None")
      .def_readonly("pose", &FrameView::pose, "4 x 4 camera-to-world")
      .def_property_readonly("pose_valid",
                             [](const FrameView& f) { return f.pose_status == "valid"; })
      .def_readonly("pose_status", &FrameView::pose_status)
      .def_readonly("segmentation", &FrameView::segmentation,
                    "H x W int32 segment ids (0 = void), or None without a segmentation")
      .def_readonly("segments", &FrameView::segments, "[{id, category_id, isthing, score}] or None")
      .def_readonly("warnings", &FrameView::warnings, "What made segments void in this frame");

  py::class_<SequenceHandle>(m, "Sequence",
                             "A posed RGB-D sequence on disk, any layout reconstruct reads "
                             "(ScanNet, 7-Scenes, TUM RGB-D, Replica, Redwood), detected")
      .def(py::init([](const std::filesystem::path& path, const std::string& segmentation,
                       const std::string& segmentation_dir, const std::string& categories,
                       const std::string& label_map, const std::string& tum_camera,
                       double max_time_diff, bool color) {
             SequenceOptions options;
             options.tum_camera = tum_camera;
             options.max_time_diff = max_time_diff;
             auto handle = std::make_unique<SequenceHandle>(
                 SequenceHandle{Sequence::open(path, options), nullptr, color});
             handle->with_color = color && handle->sequence.has_color();
             handle->segmentation = open_segmentation_reader(
                 segmentation, handle->sequence.root(), segmentation_dir, categories, label_map);
             return handle;
           }),
           py::arg("path"), py::arg("segmentation") = "none", py::arg("segmentation_dir") = "",
           py::arg("categories") = "", py::arg("label_map") = "", py::arg("tum_camera") = "",
           py::arg("max_time_diff") = 0.02, py::arg("color") = true,
           "segmentation: none | panoptic | scannet-gt, with segmentation_dir, categories and "
           "label_map as reconstruct's flags")
      .def("__len__", [](const SequenceHandle& s) { return s.sequence.size(); })
      .def("__getitem__", &frame_at, py::arg("index"))
      .def_property_readonly("layout",
                             [](const SequenceHandle& s) { return to_string(s.sequence.layout()); })
      .def_property_readonly("root", [](const SequenceHandle& s) { return s.sequence.root(); })
      .def_property_readonly(
          "intrinsics", [](const SequenceHandle& s) { return s.sequence.depth_intrinsics(); },
          "Of the depth grid, which every frame's images are on")
      .def_property_readonly("has_color", [](const SequenceHandle& s) { return s.with_color; })
      .def_property_readonly("frame_numbers", [](const SequenceHandle& s) {
        std::vector<int> numbers;
        for (std::size_t i = 0; i < s.sequence.size(); ++i)
          numbers.push_back(s.sequence.frame_number(i));
        return numbers;
      });

  py::class_<ScanView>(m, "Scan", "One posed range scan of a ScanSequence")
      .def_readonly("number", &ScanView::number,
                    "The scan number (in a rig: its place in the merged stream)")
      .def_readonly("sensor", &ScanView::sensor, "Which sensor of the rig took it (0 = path)")
      .def_readonly("points", &ScanView::points,
                    "N x 3 float32, the sensor frame, finite and within the range limits")
      .def_readonly("pose", &ScanView::pose, "4 x 4 sensor-to-world (the rig's world)")
      .def_property_readonly("pose_valid",
                             [](const ScanView& s) { return s.pose_status == "valid"; })
      .def_readonly("pose_status", &ScanView::pose_status)
      .def_readonly("segmentation", &ScanView::segmentation,
                    "N int32 segment ids (0 = void), or None without labels")
      .def_readonly("segments", &ScanView::segments, "[{id, category_id, isthing, score}] or None")
      .def_readonly("warnings", &ScanView::warnings, "What made points void in this scan")
      .def_readonly("non_finite", &ScanView::non_finite, "Points dropped as not finite")
      .def_readonly("out_of_range", &ScanView::out_of_range, "Points dropped by the range limits");

  py::class_<ScanSequenceHandle>(m, "ScanSequence",
                                 "A posed point-cloud sequence on disk (KITTI / SemanticKITTI or "
                                 "points/ + pose/), or a rig of several merged in time order, as "
                                 "reconstruct reads them (--rig-sensor)")
      .def(py::init([](const std::filesystem::path& path,
                       const std::vector<std::filesystem::path>& rig_sensors, bool labels,
                       const std::string& poses, double min_range, double max_range,
                       const std::string& categories) {
             PointSequenceOptions options;
             options.poses_file = poses;
             options.min_range = min_range;
             options.max_range = max_range;
             options.categories = categories;
             std::vector<std::filesystem::path> dirs{path};
             dirs.insert(dirs.end(), rig_sensors.begin(), rig_sensors.end());
             auto handle = std::make_unique<ScanSequenceHandle>(
                 ScanSequenceHandle{PointRig::open(dirs, options), labels});
             if (labels && !handle->rig.has_labels())
               throw InputError(path.string(),
                                "labels=True needs per-point labels (a labels/ folder, or a "
                                "'label' property in the PLY scans)");
             return handle;
           }),
           py::arg("path"), py::arg("rig_sensors") = std::vector<std::filesystem::path>{},
           py::arg("labels") = false, py::arg("poses") = "", py::arg("min_range") = -1.0,
           py::arg("max_range") = -1.0, py::arg("categories") = "",
           "rig_sensors: more sensors of the rig (reconstruct's --rig-sensor); labels: read the "
           "per-point labels (--segmentation points); poses, min_range, max_range (negative: "
           "the layout's default), categories as reconstruct's flags")
      .def("__len__", [](const ScanSequenceHandle& s) { return s.rig.size(); })
      .def("__getitem__", &scan_at, py::arg("index"))
      .def_property_readonly("layout",
                             [](const ScanSequenceHandle& s) { return to_string(s.rig.layout()); })
      .def_property_readonly("sensors", [](const ScanSequenceHandle& s) { return s.rig.sensors(); })
      .def_property_readonly("has_labels",
                             [](const ScanSequenceHandle& s) { return s.rig.has_labels(); });
}

}  // namespace pvdb::python
