// Python: Sequence (every layout reconstruct reads, with its segmentation) and Frame.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <memory>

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
    f.segments = segment_dicts(seg);
    f.warnings = seg.warnings;
  }
  return f;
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
}

}  // namespace pvdb::python
