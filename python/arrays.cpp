#include "python/arrays.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <sstream>

#include "io/image.h"

namespace pvdb::python {

namespace {
std::string shape_text(const py::array& a) {
  std::ostringstream out;
  out << "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) out << (i ? ", " : "") << a.shape(i);
  out << (a.ndim() == 1 ? ",)" : ")");
  return out.str();
}

std::string dtype_text(const py::array& a) { return py::str(a.dtype()).cast<std::string>(); }

// `value` as a numpy array (array-likes converted), or ValueError naming `name`.
py::array as_array(const py::handle& value, const char* name) {
  py::array a = py::array::ensure(value);
  if (!a) throw py::value_error(std::string(name) + " must be a numpy array");
  return a;
}

bool rows_of_scalars(const py::array& a) {
  // Row-major rows, each a packed run of pixels, so a cv::Mat with a row step can wrap it.
  const py::ssize_t pixel = a.ndim() == 3 ? a.shape(2) * a.itemsize() : a.itemsize();
  return a.strides(a.ndim() - 1) == a.itemsize() && (a.ndim() == 2 || a.strides(1) == pixel) &&
         a.strides(0) >= a.shape(1) * pixel && a.strides(0) % a.itemsize() == 0;
}

void require_size(const py::array& a, const char* name, int width, int height) {
  if (a.shape(0) != height || a.shape(1) != width) {
    throw py::value_error(std::string(name) + " has shape " + shape_text(a) +
                          ", not the depth image's " + std::to_string(height) + " x " +
                          std::to_string(width));
  }
}

// A cv::Mat viewing `a` (which must outlive it) when its layout allows, else a packed copy.
cv::Mat view_or_copy(const py::array& a, int type) {
  const int rows = static_cast<int>(a.shape(0)), cols = static_cast<int>(a.shape(1));
  if (rows_of_scalars(a))
    return cv::Mat(rows, cols, type, const_cast<void*>(a.data()),
                   static_cast<size_t>(a.strides(0)));
  cv::Mat packed(rows, cols, type);
  const py::ssize_t channels = a.ndim() == 3 ? a.shape(2) : 1;
  for (int y = 0; y < rows; ++y) {
    for (int x = 0; x < cols; ++x) {
      for (py::ssize_t c = 0; c < channels; ++c) {
        const char* from = static_cast<const char*>(a.data()) + y * a.strides(0) +
                           x * a.strides(1) + (a.ndim() == 3 ? c * a.strides(2) : 0);
        std::memcpy(packed.ptr(y, x) + c * a.itemsize(), from, a.itemsize());
      }
    }
  }
  return packed;
}
}  // namespace

cv::Mat depth_image(const py::handle& depth, double depth_scale) {
  const py::array a = as_array(depth, "depth");
  if (a.ndim() != 2)
    throw py::value_error("depth must be a 2-D array (H x W), not shape " + shape_text(a));
  if (a.shape(0) == 0 || a.shape(1) == 0) throw py::value_error("depth is empty");
  if (a.dtype().is(py::dtype::of<float>())) {
    cv::Mat metres = view_or_copy(a, CV_32F);
    // Invalid readings are 0 for the engine; NaN, infinities and negative values are invalid.
    bool clean = true;
    for (int y = 0; y < metres.rows && clean; ++y) {
      const float* row = metres.ptr<float>(y);
      for (int x = 0; x < metres.cols; ++x) clean = clean && std::isfinite(row[x]) && row[x] >= 0;
    }
    if (clean) return metres;
    cv::Mat cleaned = metres.clone();
    cleaned.forEach<float>([](float& d, const int*) {
      if (!std::isfinite(d) || d < 0) d = 0;
    });
    return cleaned;
  }
  if (a.dtype().is(py::dtype::of<std::uint16_t>())) {
    if (!(depth_scale > 0) || !std::isfinite(depth_scale))
      throw py::value_error("depth_scale must be a positive number of depth units per metre");
    return depth_to_metres(view_or_copy(a, CV_16U), depth_scale);  // as the sequence readers
  }
  throw py::value_error("depth must be float32 (metres) or uint16 (with depth_scale), not " +
                        dtype_text(a));
}

cv::Mat color_image(const py::handle& color, int width, int height) {
  const py::array a = as_array(color, "color");
  if (a.ndim() != 3 || a.shape(2) != 3)
    throw py::value_error("color must be an H x W x 3 array (RGB), not shape " + shape_text(a));
  if (!a.dtype().is(py::dtype::of<std::uint8_t>()))
    throw py::value_error("color must be uint8, not " + dtype_text(a));
  require_size(a, "color", width, height);
  return view_or_copy(a, CV_8UC3);
}

Eigen::Matrix4d pose_matrix(const py::handle& pose, const char* name) {
  const py::array a = as_array(pose, name);
  if (a.ndim() != 2 || a.shape(0) != 4 || a.shape(1) != 4)
    throw py::value_error(std::string(name) + " must be a 4 x 4 matrix, not shape " +
                          shape_text(a));
  if (a.dtype().kind() != 'f' && a.dtype().kind() != 'i' && a.dtype().kind() != 'u')
    throw py::value_error(std::string(name) + " must hold numbers, not " + dtype_text(a));
  const auto values = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = values.at(r, c);
  return m;
}

Intrinsics intrinsics_of(const py::handle& intrinsics, int width, int height) {
  if (py::isinstance<Intrinsics>(intrinsics)) {
    Intrinsics k = intrinsics.cast<Intrinsics>();
    if (k.width == 0 && k.height == 0) {
      k.width = width;
      k.height = height;
    }
    if (k.width != width || k.height != height) {
      throw py::value_error("intrinsics are for " + std::to_string(k.width) + " x " +
                            std::to_string(k.height) + " pixels, the depth image has " +
                            std::to_string(width) + " x " + std::to_string(height));
    }
    return k;
  }
  const py::array a = as_array(intrinsics, "intrinsics");
  if (a.ndim() != 2 || a.shape(0) != 3 || a.shape(1) != 3)
    throw py::value_error("intrinsics must be a 3 x 3 K matrix or an Intrinsics, not shape " +
                          shape_text(a));
  const auto k = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  Intrinsics out;
  out.fx = k.at(0, 0);
  out.fy = k.at(1, 1);
  out.cx = k.at(0, 2);
  out.cy = k.at(1, 2);
  out.width = width;
  out.height = height;
  if (!(out.fx > 0 && out.fy > 0) || !std::isfinite(out.cx) || !std::isfinite(out.cy))
    throw py::value_error("intrinsics need positive focal lengths and a finite principal point");
  return out;
}

namespace {
// Segment indices (-1 = void) for integer `ids` (0 = void) named by the segment dicts; ids
// that no dict names become void, with a warning counting their `unit`s (pixels, points).
PointSegmentation indexed_segments(const py::array& a, const py::handle& segments, const char* name,
                                   const char* unit) {
  if (a.dtype().kind() != 'i' && a.dtype().kind() != 'u')
    throw py::value_error(std::string(name) + " must hold integer segment ids, not " +
                          dtype_text(a));
  if (segments.is_none())
    throw py::value_error(std::string(name) + " needs its segments (a list of dicts)");
  PointSegmentation out;
  std::map<std::int64_t, int> index_of_id;
  int position = 0;
  for (const py::handle item : segments) {
    const std::string where = "segments[" + std::to_string(position++) + "]";
    if (!py::isinstance<py::dict>(item)) throw py::value_error(where + " must be a dict");
    const py::dict d = py::reinterpret_borrow<py::dict>(item);
    for (const char* key : {"id", "category_id", "isthing"})
      if (!d.contains(key)) throw py::value_error(where + " lacks '" + key + "'");
    const auto id = d["id"].cast<std::int64_t>();
    if (id == 0) throw py::value_error(where + ": id 0 is void, not a segment");
    if (!index_of_id.emplace(id, static_cast<int>(out.segments.size())).second)
      throw py::value_error(where + ": id " + std::to_string(id) + " appears twice");
    Segment s;
    s.category_id = d["category_id"].cast<int>();
    s.is_thing = d["isthing"].cast<bool>();
    if (d.contains("score")) s.score = d["score"].cast<float>();
    if (!std::isfinite(s.score) || s.score < 0)
      throw py::value_error(where + ": score must be a finite non-negative number");
    out.segments.push_back(s);
  }
  const auto ids = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>::ensure(a);
  const std::int64_t* id = ids.data();
  out.segment_of_point.resize(static_cast<std::size_t>(ids.size()));
  std::map<std::int64_t, std::size_t> unknown;  // id -> pixels or points
  for (std::size_t i = 0; i < out.segment_of_point.size(); ++i) {
    const auto found = id[i] == 0 ? index_of_id.end() : index_of_id.find(id[i]);
    out.segment_of_point[i] = found == index_of_id.end() ? -1 : found->second;
    if (id[i] != 0 && found == index_of_id.end()) ++unknown[id[i]];
  }
  for (const auto& [unnamed, count] : unknown) {
    out.warnings.push_back(std::string(name) + ": id " + std::to_string(unnamed) + " (" +
                           std::to_string(count) + " " + unit + ") has no segment dict, made void");
  }
  return out;
}
}  // namespace

SegmentationFrame segmentation_frame(const py::handle& ids, const py::handle& segments, int width,
                                     int height) {
  const py::array a = as_array(ids, "segmentation");
  if (a.ndim() != 2)
    throw py::value_error("segmentation must be a 2-D id image, not shape " + shape_text(a));
  if (a.dtype().kind() == 'i' || a.dtype().kind() == 'u')
    require_size(a, "segmentation", width, height);
  PointSegmentation indexed = indexed_segments(a, segments, "segmentation", "pixels");
  SegmentationFrame frame;
  frame.segment_index = cv::Mat(height, width, CV_32S);
  std::copy(indexed.segment_of_point.begin(), indexed.segment_of_point.end(),
            frame.segment_index.ptr<std::int32_t>());
  frame.segments = std::move(indexed.segments);
  frame.warnings = std::move(indexed.warnings);
  return frame;
}

std::vector<Eigen::Vector3f> point_rows(const py::handle& points) {
  const py::array a = as_array(points, "points");
  if (a.ndim() != 2 || a.shape(1) != 3)
    throw py::value_error("points must be an N x 3 array (sensor frame, metres), not shape " +
                          shape_text(a));
  if (a.dtype().kind() != 'f')
    throw py::value_error("points must be float32 or float64, not " + dtype_text(a));
  const auto xyz = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(a);
  std::vector<Eigen::Vector3f> rows(static_cast<std::size_t>(a.shape(0)));
  std::memcpy(rows.data(), xyz.data(), rows.size() * sizeof(Eigen::Vector3f));
  return rows;
}

PointSegmentation point_segmentation(const py::handle& ids, const py::handle& segments,
                                     std::size_t points) {
  const py::array a = as_array(ids, "segmentation");
  if (a.ndim() != 1 || static_cast<std::size_t>(a.shape(0)) != points)
    throw py::value_error("segmentation must hold one id per point (" + std::to_string(points) +
                          "), not shape " + shape_text(a));
  return indexed_segments(a, segments, "segmentation", "points");
}

py::array_t<std::int32_t> segment_ids(const SegmentationFrame& frame) {
  const cv::Mat& index = frame.segment_index;
  std::vector<std::int32_t> ids(index.total());
  for (int y = 0; y < index.rows; ++y) {
    const auto* row = index.ptr<std::int32_t>(y);
    for (int x = 0; x < index.cols; ++x) ids[std::size_t(y) * index.cols + x] = row[x] + 1;
  }
  return owned_array<std::int32_t>(std::move(ids), {index.rows, index.cols});
}

py::list segment_dicts(const std::vector<Segment>& segments) {
  py::list out;
  for (std::size_t i = 0; i < segments.size(); ++i) {
    const Segment& s = segments[i];
    py::dict d;
    d["id"] = i + 1;
    d["category_id"] = s.category_id;
    d["isthing"] = s.is_thing;
    d["score"] = s.score;
    out.append(d);
  }
  return out;
}

py::array mat_array(const cv::Mat& mat) {
  if (mat.depth() != CV_32F && mat.depth() != CV_8U && mat.depth() != CV_32S)
    throw std::logic_error("mat_array: unsupported image type");
  const cv::Mat packed = mat.isContinuous() ? mat : mat.clone();
  auto* owner = new cv::Mat(packed);  // shares the buffer's reference count
  py::capsule free_owner(owner, [](void* p) { delete static_cast<cv::Mat*>(p); });
  std::vector<py::ssize_t> shape{packed.rows, packed.cols};
  if (packed.channels() > 1) shape.push_back(packed.channels());
  switch (packed.depth()) {
    case CV_32F:
      return py::array_t<float>(shape, packed.ptr<float>(), free_owner);
    case CV_8U:
      return py::array_t<std::uint8_t>(shape, packed.ptr<std::uint8_t>(), free_owner);
    default:
      return py::array_t<std::int32_t>(shape, packed.ptr<std::int32_t>(), free_owner);
  }
}

py::object json_object(const std::string& text) {
  return py::module_::import("json").attr("loads")(text);
}

}  // namespace pvdb::python
