#pragma once
// A simulated scene: one triangle mesh whose every vertex belongs to one labelled object and one
// segment (a primitive part, like ScanNet's over-segmentation), cut into spatial chunks so the
// renderer can skip what a camera cannot see. World frame: metres, +Z up, floor at z = 0.
// Plain data: its makers (simulation/procedural.h, scene_from_scannet in simulation/simulate.h)
// fill it, the renderer only reads it.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace pvdb::sim {

using Rgb = std::array<std::uint8_t, 3>;

// A row of the scene's label table (ScanNet v2 TSV): raw category id and name -> nyu40 id.
struct RawCategory {
  int id = 0;
  std::string name;
  int nyu40 = 0;
};

struct SceneObject {
  int category = 0;          // nyu40 id (ScanNet benchmark classes: io/categories.h)
  std::string raw_category;  // the name in the label table / aggregation
  Rgb color{};
  Eigen::AlignedBox3d bounds;  // of the object's vertices
};

struct SceneChunk {
  int first_face = 0, face_count = 0;
  Eigen::AlignedBox3f bounds;
};

struct Scene {
  std::string name;
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Rgb> colors;                   // per vertex
  std::vector<std::int32_t> vertex_object;   // per vertex: index into objects
  std::vector<std::int32_t> vertex_segment;  // per vertex: part id
  std::vector<std::array<std::int32_t, 3>> faces;
  std::vector<std::int32_t> face_object;  // per face: index into objects
  std::vector<SceneChunk> chunks;         // disjoint face ranges covering all faces
  std::vector<SceneObject> objects;
  std::vector<RawCategory> label_table;  // covers every object's raw_category
  // Floor rectangles the camera tour visits in order (one per room or corridor); may be empty.
  std::vector<Eigen::AlignedBox2d> rooms;
  double floor_z = 0.0;  // floor height the camera height is measured from
  int segment_count = 0;
};

// Builds a Scene from primitives. Large faces are subdivided so that vertices are at most
// `spacing` apart, and cut into chunks of at most `chunk_size` metres.
class SceneBuilder {
 public:
  explicit SceneBuilder(Scene& scene, double spacing = 0.04, double chunk_size = 1.0)
      : scene_(scene), spacing_(spacing), chunk_size_(chunk_size) {}

  // Starts a new object; later parts belong to it. Returns its index.
  int begin_object(int category, const std::string& raw_category, Rgb color);
  // A rigid placement of parts: rotation about +Z by `yaw` radians, then translation.
  void set_placement(double yaw, const Eigen::Vector3d& translation);

  // Bits of the `faces` mask of add_box: which box faces to emit.
  enum BoxFace : unsigned {
    kMinX = 1,
    kMaxX = 2,
    kMinY = 4,
    kMaxY = 8,
    kMinZ = 16,
    kMaxZ = 32,
    kAllFaces = 63,
    kNoBottom = 47
  };
  // An axis-aligned box in placement coordinates, in the current object's colour (or `color`).
  void add_box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, unsigned faces = kNoBottom);
  void add_box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, unsigned faces, Rgb color);
  // A vertical cylinder standing on `base` (placement coordinates), with top and/or bottom caps.
  void add_cylinder(const Eigen::Vector3d& base, double radius, double height, bool top_cap,
                    bool bottom_cap, Rgb color);
  // A planar parallelogram origin + s*u + t*v, s,t in [0,1], as its own segment.
  void add_quad(const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& v,
                Rgb color);

 private:
  int add_vertex(const Eigen::Vector3d& p, Rgb color);
  void add_face(int a, int b, int c);
  void close_chunk();
  void grid_quad(const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& v,
                 Rgb color);
  Eigen::Vector3d place(const Eigen::Vector3d& p) const { return rotation_ * p + translation_; }

  Scene& scene_;
  double spacing_, chunk_size_;
  int object_ = -1;
  int segment_ = -1;
  Eigen::Matrix3d rotation_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation_ = Eigen::Vector3d::Zero();
  int chunk_first_face_ = 0;
};

}  // namespace pvdb::sim
