#pragma once
// numpy <-> engine types for the Python module. Inputs are checked (dtype, shape, finiteness
// where it matters) and rejected with ValueError naming the argument; float32 depth and uint8
// colour in C order are wrapped without a copy. Outputs hand their buffers to numpy (no copy).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "io/camera.h"
#include "io/segmentation.h"

namespace pvdb::python {

namespace py = pybind11;

// Depth in metres as CV_32F: float32 (metres, wrapped when C-contiguous) or uint16 divided by
// `depth_scale` (units per metre; 0 and 65535 invalid, as the sequence readers convert).
// Non-finite and negative depths read as invalid (0).
cv::Mat depth_image(const py::handle& depth, double depth_scale);

// HxWx3 uint8 RGB on the depth grid (wrapped when C-contiguous).
cv::Mat color_image(const py::handle& color, int width, int height);

// A 4x4 camera-to-world matrix from any array-like of that shape.
Eigen::Matrix4d pose_matrix(const py::handle& pose, const char* name);

// An Intrinsics object, or a 3x3 K array-like with the size taken from the depth image.
Intrinsics intrinsics_of(const py::handle& intrinsics, int width, int height);

// An integer id image (0 = void) plus segment dicts {id, category_id, isthing, score?} as the
// engine's segmentation; ids in the image that no dict names become void, with a warning.
SegmentationFrame segmentation_frame(const py::handle& ids, const py::handle& segments, int width,
                                     int height);

// An N x 3 float array of points (sensor frame, metres).
std::vector<Eigen::Vector3f> point_rows(const py::handle& points);

// One integer id per point (0 = void) plus segment dicts, as the engine's point segmentation.
PointSegmentation point_segmentation(const py::handle& ids, const py::handle& segments,
                                     std::size_t points);

// A segmentation as an int32 id image (segment index + 1, 0 = void) and its segments' dicts
// (id = index + 1), for images and scans alike.
py::array_t<std::int32_t> segment_ids(const SegmentationFrame& frame);
py::list segment_dicts(const std::vector<Segment>& segments);

// cv::Mat (CV_32F or CV_8UC3) -> numpy array owning a copy-free reference to the Mat's buffer.
py::array mat_array(const cv::Mat& mat);

// A vector's buffer handed to numpy as `Scalar`s of `shape` (the vector moves into the array's
// owner); elements such as Eigen::Vector3f or std::array<uint8_t, 3> are rows of scalars.
template <typename Scalar, typename Element>
py::array_t<Scalar> owned_array(std::vector<Element>&& values, std::vector<py::ssize_t> shape) {
  static_assert(sizeof(Element) % sizeof(Scalar) == 0, "elements must be rows of scalars");
  auto* owner = new std::vector<Element>(std::move(values));
  py::capsule free_owner(owner, [](void* p) { delete static_cast<std::vector<Element>*>(p); });
  return py::array_t<Scalar>(shape, reinterpret_cast<const Scalar*>(owner->data()), free_owner);
}

// nlohmann JSON text -> Python objects (dict, list, ...), through the json module.
py::object json_object(const std::string& text);

}  // namespace pvdb::python
