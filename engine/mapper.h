#pragma once
// The Mapper runs one posed frame (with an optional panoptic segmentation) end to end:
// preprocess -> band leaves -> pass 1 (TSDF + contingency) -> association -> pass 2 (votes) ->
// class votes. It owns the map. A frame is either a pinhole depth image (RGB-D, FrameInput) or a
// set of points with a sensor origin (LiDAR, PointFrameInput): the two sensor front ends differ
// only in how they find the band voxels and each voxel's label; association, votes, merging and
// everything after are one code path. OpenVDB stays behind the pimpl, so this header is cheap.
// Deterministic: the same frames and options give the same map, mesh and .vdb bytes for any
// thread count (TBB runs inside each call). Calls on one Mapper must not overlap.
#include <Eigen/Core>
#include <filesystem>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "association/merge_evidence.h"
#include "association/outliers.h"
#include "association/policy.h"
#include "engine/instance_table.h"
#include "io/camera.h"
#include "io/mesh.h"
#include "io/segmentation.h"

namespace pvdb {

enum class MeshColor { kRgb, kSemantic, kInstance };

// Weight of one point's observation along its ray: 1 everywhere (vdbfusion's constant), or 1 down
// to one voxel behind the surface, then falling linearly to 0 at -truncation (voxblox's drop-off).
enum class PointWeighting { kConstant, kLinear };

// How a scan's points reach the map: each point as one ray (vdbfusion, voxblox's simple
// integrator), or the points that fall into one voxel (and show one segment) as one ray of their
// mean, weighted by their count (voxblox's merged integrator).
enum class PointIntegrator { kSimple, kMerged };

struct MapperOptions {
  double voxel_size = 0.05;
  double truncation = 0.0;  // metres; 0 = 3 voxels
  bool with_color = true;
  double scale = 1.0;       // input resolution, of the depth image
  double depth_min = 0.1, depth_max = 5.0;
  float max_weight = 10000.0f;
  bool carve = false;
  double label_band = 0.0;  // |sdf| (metres) within which a voxel takes the pixel's label; 0 = truncation
  association::AssociationOptions association;
  association::OutlierOptions outliers;  // of detection voxels, before association
  // Online merging of map instances that detections keep covering together (any classes).
  bool merge_instances = true;
  bool absorb_fragments = true;  // gated LAP: finish() runs absorb_fragments()
  int fragment_frames = 2;       // absorb: matched in at most this many frames after its first
  // absorb: a fragment born from a detection with at least this share of its voxels on one
  // instance joins that one whatever the two classes (0 = only into an instance of its class)
  double fragment_inside = 0.5;
  // Gated LAP: finish() gives each separate piece of an id holding at least this share of its
  // voxels an id of its own (0 = off), for ids with at least split_min_apart frames whose part
  // touched the detection matching the id nowhere.
  double split_share = 0.2;
  int split_min_apart = 2;
  // ... and at least this share of the frames that matched the id (a long-tracked object with a
  // few such frames in many, as the sparse points of a LiDAR map give, is one object)
  double split_min_apart_share = 0.08;
  association::MergeOptions merge;
  int min_segment_pixels =
      25;  // full-resolution pixels (counted as pixels x scale^2 after scaling)
  double class_threshold = 0.45; // eq. 2's theta
  bool released_vote = false;    // eq. 1 flip sets W := w - W (released code) instead of w
  bool tsdf_vote_weight = false;  // eq. 1's w is the voxel's TSDF weight (else 1, as released)
  bool scores_as_votes = true;   // class votes add the segment score (1 when absent)
  // Point frames: observation weighting, and the fewest points a segment needs to count.
  PointWeighting point_weighting = PointWeighting::kConstant;
  PointIntegrator point_integrator = PointIntegrator::kSimple;
  int min_segment_points = 10;

  double effective_truncation() const { return truncation > 0 ? truncation : 3 * voxel_size; }
  nlohmann::json to_json() const;
};

struct FrameInput {
  int frame_number = 0;
  cv::Mat depth;  // CV_32F metres on the depth camera grid (0 = invalid)
  cv::Mat color;  // CV_8UC3 RGB on the same grid, or empty
  Intrinsics intrinsics;  // of `depth`
  Eigen::Matrix4d camera_to_world = Eigen::Matrix4d::Identity();
  const SegmentationFrame* segmentation = nullptr;  // on the depth grid, or null
};

// One scan of a range sensor: points in the sensor frame, the sensor-to-world pose (its translation
// is the ray origin) and optionally one segment per point.
struct PointFrameInput {
  int frame_number = 0;
  std::vector<Eigen::Vector3f> points;  // sensor frame, metres
  Eigen::Matrix4d sensor_to_world = Eigen::Matrix4d::Identity();
  const PointSegmentation* segmentation = nullptr;  // segment_of_point per point, or null
};

struct FrameStats {
  double preprocess_ms = 0, band_ms = 0, integrate_ms = 0, associate_ms = 0, vote_ms = 0;
  std::size_t band_leaves = 0, valid_pixels = 0;  // point frames: valid points
  int detections = 0, targets = 0, matches = 0, new_instances = 0, stuff_segments = 0, merges = 0;
  std::size_t outlier_voxels = 0;
};

class Mapper {
 public:
  explicit Mapper(const MapperOptions& options);
  ~Mapper();
  Mapper(Mapper&&) noexcept;
  Mapper& operator=(Mapper&&) noexcept;

  // Integrates one frame. Throws std::invalid_argument for a non-finite pose or images whose
  // sizes disagree with the intrinsics.
  FrameStats integrate(const FrameInput& frame);
  // Integrates one scan. Throws std::invalid_argument for a non-finite pose or a segmentation
  // whose length differs from the points'. Non-finite points and points at the origin are skipped.
  FrameStats integrate(const PointFrameInput& frame);

  // Gated LAP only (the other methods count no matched frames; 0 there): merges each thing
  // instance that at most options().fragment_frames frames matched after the one that created it
  // (a fragment, mostly of a 2D split of an object another id holds) into the instance its voxels
  // touch most (face contacts, ties to the lower id) among those of its class and the one it was
  // born inside (InstanceRecord::born_inside, whatever its class); a fragment touching none of
  // them stays. Returns how many.
  int absorb_fragments();
  // Gated LAP only (0 elsewhere, or with options().split_share 0): an id whose voxels lie in
  // separate pieces (26-connected sets), and that frames matched with a part lying apart (a second
  // detection of its class inside it, sharing no voxel face with the detection matching it) at
  // least options().split_min_apart times, held two objects, mostly since one merged detection
  // gave them one id: each piece but the largest holding at least options().split_share of its
  // voxels takes a new id with the same votes and frames. Returns how many pieces.
  int split_pieces();
  // After the last frame: absorb_fragments() when options().absorb_fragments, then
  // split_pieces(); what each did. reconstruct and the Python module's finish() call it before
  // writing the mesh and map.
  struct FinishCounts {
    int fragments_absorbed = 0, pieces_split = 0;
  };
  FinishCounts finish();

  // Mesh of the observed surface: vertex colour by `color`, instance ids, labels (instance class).
  Mesh mesh(MeshColor color = MeshColor::kRgb) const;
  // Writes map, options and instance table to one .vdb file, atomically.
  void save(const std::filesystem::path& path) const;
  // Reads a map written by save(); throws InputError naming the file.
  static Mapper load(const std::filesystem::path& path);
  // Reads a map written by save() to continue a run with `options`: grids and instance table
  // exactly as saved, so further frames give the map an uninterrupted run would. Throws
  // InputError naming the file when it is unreadable or its voxel size, truncation or colour
  // differ from `options`.
  static Mapper resume(const std::filesystem::path& path, const MapperOptions& options);

  const MapperOptions& options() const;
  const InstanceTable& instances() const;
  // instances.json content: the table with per-instance voxel counts; ids that own no voxels and
  // were not merged into another are left out.
  nlohmann::json instances_json() const;

  std::size_t leaf_count() const;
  std::size_t observed_voxel_count() const;
  std::size_t core_memory_bytes() const;  // tsdf + weight + instance + instance_weight
  std::size_t memory_bytes() const;       // all grids

  // Voxel-level access for tests and evaluation (world metres -> nearest voxel).
  struct VoxelSample {
    bool observed = false;
    float tsdf = 0, weight = 0, instance_weight = 0;
    std::int32_t instance = 0;
  };
  VoxelSample sample(const Eigen::Vector3d& world) const;

  struct Impl;

 private:
  explicit Mapper(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

MeshColor parse_mesh_color(const std::string& text);  // rgb | semantic | instance
PointWeighting parse_point_weighting(const std::string& text);  // constant | linear
const char* to_string(PointWeighting weighting);
PointIntegrator parse_point_integrator(const std::string& text);  // merged | simple
const char* to_string(PointIntegrator integrator);

}  // namespace pvdb
