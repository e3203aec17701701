// Python: Intrinsics, Mapper (integrate, mesh, instances, save / load / resume) and Mesh.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>

#include "apps/options.h"
#include "io/ply.h"
#include "python/arrays.h"
#include "python/bindings.h"
#include "python/mapper_handle.h"

namespace pvdb::python {

namespace {
// The options of `panopticvdb reconstruct` from Python keywords (voxel_size= for --voxel-size),
// parsed and checked by the CLI's own flag set, so names, defaults and messages are the CLI's.
MapperOptions options_from_keywords(const py::kwargs& keywords) {
  CLI::App app("Mapper");
  apps::MapperCliOptions flags;
  flags.add_to(app);
  std::vector<std::string> args;
  for (const auto& [key, value] : keywords) {
    const std::string name = key.cast<std::string>();
    if (value.is_none()) continue;  // the default
    std::string flag = "--" + name;
    std::replace(flag.begin(), flag.end(), '_', '-');
    const CLI::Option* option = app.get_option_no_throw(flag);
    if (!option || name.find('-') != std::string::npos)
      throw py::type_error("Mapper() got an unexpected keyword argument '" + name + "'");
    if (option->get_expected_min() == 0) {  // a switch: True or False
      if (!py::isinstance<py::bool_>(value))
        throw py::type_error("Mapper(): " + name + " must be True or False");
      if (value.cast<bool>()) args.push_back(flag);
      continue;
    }
    if (py::isinstance<py::bool_>(value))
      throw py::type_error("Mapper(): " + name + " takes a value, not True or False");
    args.push_back(flag);
    args.push_back(py::str(value).cast<std::string>());
  }
  std::reverse(args.begin(), args.end());  // CLI11 takes them last first
  try {
    app.parse(args);
  } catch (const CLI::ParseError& e) {
    throw py::value_error(e.what());
  }
  return flags.resolve();  // std::invalid_argument -> ValueError
}

py::dict stats_dict(const FrameStats& s, int frame, const std::vector<std::string>& warnings) {
  py::dict d;
  d["frame"] = frame;
  d["preprocess_ms"] = s.preprocess_ms;
  d["band_ms"] = s.band_ms;
  d["integrate_ms"] = s.integrate_ms;
  d["associate_ms"] = s.associate_ms;
  d["vote_ms"] = s.vote_ms;
  d["band_leaves"] = s.band_leaves;
  d["valid_pixels"] = s.valid_pixels;
  d["detections"] = s.detections;
  d["targets"] = s.targets;
  d["matches"] = s.matches;
  d["new_instances"] = s.new_instances;
  d["stuff_segments"] = s.stuff_segments;
  d["merges"] = s.merges;
  d["outlier_voxels"] = s.outlier_voxels;
  d["warnings"] = warnings;
  return d;
}

// Integrates `in` (an RGB-D or a point frame) without the GIL, numbered `frame` or next.
template <typename Input>
py::dict integrate_frame(MapperHandle& self, Input& in, std::optional<int> frame,
                         const std::vector<std::string>& warnings) {
  FrameStats stats;
  {
    py::gil_scoped_release unlocked;
    const std::lock_guard<std::mutex> guard(self.lock);
    in.frame_number = frame.value_or(self.next_frame);
    stats = self.mapper.integrate(in);
    self.next_frame = in.frame_number + 1;
  }
  self.stats.push_back(stats_dict(stats, in.frame_number, warnings));
  return self.stats.back();
}

// A mapper continues numbering after the last frame its instances saw.
std::unique_ptr<MapperHandle> handle_of(Mapper mapper) {
  auto handle = std::make_unique<MapperHandle>(std::move(mapper));
  for (const InstanceRecord& r : handle->mapper.instances().records())
    handle->next_frame = std::max(handle->next_frame, r.last_frame + 1);
  return handle;
}

// The mesh's arrays view one shared Mesh, which save() writes.
struct MeshArrays {
  std::shared_ptr<Mesh> mesh;
  py::array vertices, faces, colors, instance, label;
};

template <typename Scalar, typename Element>
py::array view(const std::shared_ptr<Mesh>& mesh, const std::vector<Element>& values,
               py::ssize_t columns) {
  static_assert(sizeof(Element) == sizeof(Scalar) * (sizeof(Element) / sizeof(Scalar)));
  auto* owner = new std::shared_ptr<Mesh>(mesh);
  py::capsule release(owner, [](void* p) { delete static_cast<std::shared_ptr<Mesh>*>(p); });
  std::vector<py::ssize_t> shape{static_cast<py::ssize_t>(values.size())};
  if (columns > 1) shape.push_back(columns);
  return py::array_t<Scalar>(shape, reinterpret_cast<const Scalar*>(values.data()), release);
}

MeshArrays mesh_arrays(Mesh&& built) {
  MeshArrays out;
  out.mesh = std::make_shared<Mesh>(std::move(built));
  const Mesh& m = *out.mesh;
  out.vertices = view<float>(out.mesh, m.vertices, 3);
  out.faces = view<std::int32_t>(out.mesh, m.faces, 3);
  out.colors = view<std::uint8_t>(out.mesh, m.colors, 3);
  out.instance = view<std::int32_t>(out.mesh, m.instances, 1);
  out.label = view<std::int32_t>(out.mesh, m.labels, 1);
  return out;
}
}  // namespace

void bind_mapper(py::module_& m) {
  py::class_<Intrinsics>(m, "Intrinsics", "Pinhole intrinsics (OpenCV convention) of a W x H grid")
      .def(py::init([](double fx, double fy, double cx, double cy, int width, int height) {
             Intrinsics k{fx, fy, cx, cy, width, height};
             if (!(fx > 0 && fy > 0) || width < 0 || height < 0)
               throw py::value_error("Intrinsics need positive focal lengths and sizes >= 0");
             return k;
           }),
           py::arg("fx"), py::arg("fy"), py::arg("cx"), py::arg("cy"), py::arg("width") = 0,
           py::arg("height") = 0)
      .def_readwrite("fx", &Intrinsics::fx)
      .def_readwrite("fy", &Intrinsics::fy)
      .def_readwrite("cx", &Intrinsics::cx)
      .def_readwrite("cy", &Intrinsics::cy)
      .def_readwrite("width", &Intrinsics::width)
      .def_readwrite("height", &Intrinsics::height)
      .def_property_readonly("K",
                             [](const Intrinsics& k) {
                               Eigen::Matrix3d K;
                               K << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1;
                               return K;
                             })
      .def("scaled", &Intrinsics::scaled, py::arg("s"),
           "The same camera resampled to round(width*s) x round(height*s) pixels")
      .def("__repr__", [](const Intrinsics& k) {
        return "Intrinsics(fx=" + std::to_string(k.fx) + ", fy=" + std::to_string(k.fy) +
               ", cx=" + std::to_string(k.cx) + ", cy=" + std::to_string(k.cy) +
               ", width=" + std::to_string(k.width) + ", height=" + std::to_string(k.height) + ")";
      });

  py::class_<MeshArrays>(m, "Mesh", "A triangle mesh of the map's surface as numpy arrays")
      .def_readonly("vertices", &MeshArrays::vertices, "N x 3 float32, metres")
      .def_readonly("faces", &MeshArrays::faces, "M x 3 int32 vertex indices")
      .def_readonly("colors", &MeshArrays::colors, "N x 3 uint8")
      .def_readonly("instance", &MeshArrays::instance, "N int32 instance ids (0 = none)")
      .def_readonly("label", &MeshArrays::label, "N int32 instance classes (0 = void)")
      .def(
          "save",
          [](const MeshArrays& mesh, const std::filesystem::path& path) {
            write_ply(path, *mesh.mesh);
          },
          py::arg("path"), "Writes a binary PLY (vertex colour, instance, label), atomically")
      .def("__len__", [](const MeshArrays& mesh) { return mesh.mesh->vertices.size(); });

  py::class_<MapperHandle>(m, "Mapper",
                           "A panoptic TSDF map. Keywords are the options of `panopticvdb "
                           "reconstruct` with dashes as underscores (voxel_size=0.05, "
                           "association='lap', carve=True, ...), with the same defaults")
      .def(py::init([](const py::kwargs& keywords) {
        return std::make_unique<MapperHandle>(Mapper(options_from_keywords(keywords)));
      }))
      .def(
          "integrate",
          [](MapperHandle& self, const py::handle& depth, const py::handle& intrinsics,
             const py::handle& pose, const py::handle& color, const py::handle& segmentation,
             const py::handle& segments, double depth_scale, std::optional<int> frame) {
            FrameInput in;
            in.depth = depth_image(depth, depth_scale);
            const int width = in.depth.cols, height = in.depth.rows;
            in.intrinsics = intrinsics_of(intrinsics, width, height);
            in.camera_to_world = pose_matrix(pose, "pose");
            if (!color.is_none()) in.color = color_image(color, width, height);
            SegmentationFrame seg;
            if (!segmentation.is_none()) {
              seg = segmentation_frame(segmentation, segments, width, height);
              in.segmentation = &seg;
            } else if (!segments.is_none()) {
              throw py::value_error("segments given without a segmentation id image");
            }
            return integrate_frame(self, in, frame, seg.warnings);
          },
          py::arg("depth"), py::arg("intrinsics"), py::arg("pose"), py::arg("color") = py::none(),
          py::arg("segmentation") = py::none(), py::arg("segments") = py::none(),
          py::arg("depth_scale") = 1000.0, py::arg("frame") = py::none(),
          "Integrates one frame: depth (H x W float32 metres, or uint16 / depth_scale), "
          "intrinsics (3 x 3 K or Intrinsics), pose (4 x 4 camera-to-world), color (H x W x 3 "
          "uint8 RGB), segmentation (H x W integer ids, 0 = void) with segments [{id, "
          "category_id, isthing, score}]; frame numbers count on from 0 unless given. Returns "
          "the frame's stats")
      .def(
          "integrate_points",
          [](MapperHandle& self, const py::handle& points, const py::handle& pose,
             const py::handle& segmentation, const py::handle& segments, std::optional<int> frame) {
            PointFrameInput in;
            in.points = point_rows(points);
            in.sensor_to_world = pose_matrix(pose, "pose");
            PointSegmentation seg;
            if (!segmentation.is_none()) {
              seg = point_segmentation(segmentation, segments, in.points.size());
              in.segmentation = &seg;
            } else if (!segments.is_none()) {
              throw py::value_error("segments given without per-point segmentation ids");
            }
            return integrate_frame(self, in, frame, seg.warnings);
          },
          py::arg("points"), py::arg("pose"), py::arg("segmentation") = py::none(),
          py::arg("segments") = py::none(), py::arg("frame") = py::none(),
          "Integrates one range scan (LiDAR): points N x 3 in the sensor frame, pose 4 x 4 "
          "sensor-to-world (the sensor at its translation), optional per-point segment ids "
          "(0 = void) with segments [{id, category_id, isthing, score}]; as reconstruct on a "
          "point-cloud sequence. Returns the scan's stats")
      .def(
          "mesh",
          [](MapperHandle& self, const std::string& color) {
            const MeshColor how = parse_mesh_color(color);
            Mesh built;
            {
              py::gil_scoped_release unlocked;
              const std::lock_guard<std::mutex> guard(self.lock);
              built = self.mapper.mesh(how);
            }
            return mesh_arrays(std::move(built));
          },
          py::arg("color") = "rgb", "The observed surface; vertex colour rgb | semantic | instance")
      .def(
          "finish",
          [](MapperHandle& self) {
            Mapper::FinishCounts counts;
            {
              py::gil_scoped_release unlocked;
              const std::lock_guard<std::mutex> guard(self.lock);
              counts = self.mapper.finish();
            }
            py::dict out;
            out["fragments_absorbed"] = counts.fragments_absorbed;
            out["pieces_split"] = counts.pieces_split;
            return out;
          },
          "After the last frame, as reconstruct does: with lap, each instance at most "
          "fragment_frames (2) later frames matched joins the instance it touches most of its "
          "class or the one it was born inside (absorb_fragments, fragment_inside), then each "
          "separate piece of an instance matched in parts "
          "holding at least split_share of its voxels takes an id of its own. Returns "
          "{'fragments_absorbed': n, 'pieces_split': m}")
      .def(
          "instances",
          [](const MapperHandle& self) {
            const py::object table = json_object(self.mapper.instances_json().dump());
            return py::object(table["instances"]);
          },
          "The instances that own voxels, as in instances.json")
      .def(
          "save",
          [](MapperHandle& self, const std::filesystem::path& path) {
            py::gil_scoped_release unlocked;
            const std::lock_guard<std::mutex> guard(self.lock);
            self.mapper.save(path);
          },
          py::arg("path"), "Writes the map (.vdb, as reconstruct's map.vdb), atomically")
      .def_static(
          "load",
          [](const std::filesystem::path& path) {
            py::gil_scoped_release unlocked;
            return handle_of(Mapper::load(path));
          },
          py::arg("path"), "Reads a map written by save() or reconstruct, to mesh or evaluate")
      .def_static(
          "resume",
          [](const std::filesystem::path& path, const py::kwargs& keywords) {
            const MapperOptions options = options_from_keywords(keywords);
            py::gil_scoped_release unlocked;
            return handle_of(Mapper::resume(path, options));
          },
          py::arg("path"),
          "Reads a saved map to integrate further frames with these options (voxel size, "
          "truncation and colour must match the file)")
      .def_property_readonly(
          "stats", [](const MapperHandle& self) { return self.stats; },
          "Per integrated frame, the dict integrate() returned")
      .def_property_readonly("options",
                             [](const MapperHandle& self) {
                               return json_object(self.mapper.options().to_json().dump());
                             })
      .def_property_readonly(
          "observed_voxels",
          [](const MapperHandle& self) { return self.mapper.observed_voxel_count(); })
      .def_property_readonly("leaf_count",
                             [](const MapperHandle& self) { return self.mapper.leaf_count(); })
      .def_property_readonly("memory_bytes",
                             [](const MapperHandle& self) { return self.mapper.memory_bytes(); })
      .def(
          "sample",
          [](const MapperHandle& self, const Eigen::Vector3d& world) {
            const Mapper::VoxelSample s = self.mapper.sample(world);
            py::dict d;
            d["observed"] = s.observed;
            d["tsdf"] = s.tsdf;
            d["weight"] = s.weight;
            d["instance"] = s.instance;
            d["instance_weight"] = s.instance_weight;
            return d;
          },
          py::arg("point"), "The voxel nearest a world point (metres)");
}

}  // namespace pvdb::python
