#include "engine/point_integrator.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "engine/leaf_cells.h"

namespace pvdb {

namespace {

using detail::kLeafDim;
using detail::kLeafVoxels;
using openvdb::Coord;

// Points per band task: fixed, so the pairs come out the same for any thread count.
constexpr std::size_t kChunk = 2048;

// One ray crossing one leaf cell.
struct LeafPoint {
  std::uint64_t key;
  std::uint32_t point;
  bool operator<(const LeafPoint& o) const { return key != o.key ? key < o.key : point < o.point; }
  bool operator==(const LeafPoint& o) const { return key == o.key && point == o.point; }
};

// A point's ray in voxel-index space: unit direction, range d, band [near, far] along it.
struct Ray {
  Eigen::Vector3d dir;
  double range, near, far;
};

Ray ray_of(const Eigen::Vector3d& point_q, const Eigen::Vector3d& origin_q, double trunc_q,
           bool carve) {
  const Eigen::Vector3d v = point_q - origin_q;
  Ray r;
  r.range = v.norm();
  r.dir = v / r.range;
  r.near = carve ? 0.0 : std::max(r.range - trunc_q, 0.0);
  r.far = r.range + trunc_q;
  return r;
}

}  // namespace

float point_weight(PointWeighting weighting, float sdf, float truncation, float epsilon) {
  if (weighting == PointWeighting::kConstant || sdf >= -epsilon || truncation <= epsilon)
    return 1.0f;
  return std::max(0.0f, (truncation + sdf) / (truncation - epsilon));
}

PointBand point_band(const PointFrame& frame, const MapGrids& grids,
                     const PointIntegrationOptions& options) {
  const double vs = grids.settings.voxel_size;
  const double trunc_q = grids.settings.truncation / vs;
  const Eigen::Vector3d origin_q = frame.origin / vs;
  const std::size_t n = frame.points.size();
  const std::size_t chunks = (n + kChunk - 1) / kChunk;
  std::vector<std::vector<LeafPoint>> parts(chunks);
  tbb::parallel_for(std::size_t{0}, chunks, [&](std::size_t c) {
    std::vector<LeafPoint>& out = parts[c];
    auto exists = grids.tsdf->getConstAccessor();
    for (std::size_t i = c * kChunk; i < std::min(n, (c + 1) * kChunk); ++i) {
      const auto point = static_cast<std::uint32_t>(i);
      const Ray r = ray_of(frame.points[i] / vs, origin_q, trunc_q, false);
      const Eigen::Vector3d a = origin_q + r.dir * r.near, b = origin_q + r.dir * r.far;
      detail::walk_leaf_cells(a, b, [&](const Coord& cell) {
        out.push_back({detail::cell_key(cell), point});
      });
      if (options.carve && r.near > 0) {
        detail::walk_leaf_cells(origin_q, a, [&](const Coord& cell) {
          if (exists.probeConstLeaf(detail::origin_of_cell(cell)))
            out.push_back({detail::cell_key(cell), point});
        });
      }
    }
  });
  std::vector<std::size_t> offset(chunks + 1, 0);
  for (std::size_t c = 0; c < chunks; ++c) offset[c + 1] = offset[c] + parts[c].size();
  std::vector<LeafPoint> pairs(offset[chunks]);
  tbb::parallel_for(std::size_t{0}, chunks, [&](std::size_t c) {
    std::copy(parts[c].begin(), parts[c].end(),
              pairs.begin() + static_cast<std::ptrdiff_t>(offset[c]));
  });
  parts.clear();
  // Keys are unique after dedup, so the order is total and the sort's result is fixed.
  tbb::parallel_sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  PointBand band;
  band.points.reserve(pairs.size());
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    if (k == 0 || pairs[k].key != pairs[k - 1].key) {
      band.origins.push_back(detail::origin_of_cell(detail::cell_of_key(pairs[k].key)));
      band.first.push_back(static_cast<std::uint32_t>(k));
    }
    band.points.push_back(pairs[k].point);
  }
  band.first.push_back(static_cast<std::uint32_t>(pairs.size()));
  return band;
}

IntegrationResult integrate_points(MapGrids& grids, const std::vector<LeafSet>& leaves,
                                   const PointBand& band, const PointFrame& frame,
                                   const PointIntegrationOptions& options,
                                   const PointLabelPass* labels) {
  const double vs = grids.settings.voxel_size;
  const float trunc = static_cast<float>(grids.settings.truncation);
  const float label_band = options.label_band > 0 ? options.label_band : trunc;
  const double trunc_q = trunc / vs;
  const float epsilon = static_cast<float>(vs);
  const Eigen::Vector3d origin_q = frame.origin / vs;
  const float max_weight = options.max_weight;

  IntegrationResult result;
  if (labels) {
    result.voxel_segment.assign(leaves.size() * kLeafVoxels, -1);
    result.labelled.assign(leaves.size() * kMaskWords, 0);
  }
  std::optional<LabelTallies> tallies;
  if (labels) tallies.emplace(*labels);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const auto& range) {
    LabelTallies::Tally* tally = labels ? &tallies->local() : nullptr;
    float best_abs[kLeafVoxels];
    std::int32_t best_segment[kLeafVoxels];
    for (std::size_t li = range.begin(); li != range.end(); ++li) {
      const LeafSet& leaf = leaves[li];
      const Coord o = leaf.tsdf->origin();
      const Eigen::Vector3d lo = Eigen::Vector3d(o.x(), o.y(), o.z()).array() - 0.5;
      const Eigen::Vector3d hi = lo.array() + kLeafDim;
      float* tsdf = leaf.tsdf->buffer().data();
      float* weight = leaf.weight->buffer().data();
      if (labels)
        std::fill(best_abs, best_abs + kLeafVoxels, std::numeric_limits<float>::infinity());
      for (std::uint32_t k = band.first[li]; k < band.first[li + 1]; ++k) {
        const std::uint32_t i = band.points[k];
        const Ray r = ray_of(frame.points[i] / vs, origin_q, trunc_q, options.carve);
        // The part of the ray's segment inside this leaf's box (slab clipping).
        double t_in = r.near, t_out = r.far;
        for (int a = 0; a < 3 && t_in <= t_out; ++a) {
          if (std::abs(r.dir[a]) < 1e-12) {
            if (origin_q[a] < lo[a] || origin_q[a] > hi[a]) t_in = t_out + 1;
            continue;
          }
          double t0 = (lo[a] - origin_q[a]) / r.dir[a], t1 = (hi[a] - origin_q[a]) / r.dir[a];
          if (t0 > t1) std::swap(t0, t1);
          t_in = std::max(t_in, t0);
          t_out = std::min(t_out, t1);
        }
        if (t_in > t_out) continue;
        const std::int32_t segment = labels ? (*labels->segment_of_point)[i] : -1;
        detail::walk_cells(
            origin_q + r.dir * t_in, origin_q + r.dir * t_out, 1.0, [&](const Coord& c) {
              const int x = c.x() - o.x(), y = c.y() - o.y(), z = c.z() - o.z();
              if (x < 0 || y < 0 || z < 0 || x >= kLeafDim || y >= kLeafDim || z >= kLeafDim)
                return;
              const double along = (Eigen::Vector3d(c.x(), c.y(), c.z()) - origin_q).dot(r.dir);
              const float sdf = static_cast<float>((r.range - along) * vs);
              if (sdf < -trunc || (!options.carve && sdf > trunc)) return;
              const float w = point_weight(options.weighting, sdf, trunc, epsilon);
              if (!(w > 0)) return;
              const int n = (x << 6) | (y << 3) | z;
              const float obs = std::min(sdf, trunc);
              const float w_old = weight[n];
              const float w_new = w_old + w;
              tsdf[n] = (tsdf[n] * w_old + obs * w) / w_new;
              weight[n] = std::min(w_new, max_weight);
              leaf.tsdf->setValueOn(n);
              leaf.weight->setValueOn(n);
              leaf.instance->setValueOn(n);
              leaf.instance_weight->setValueOn(n);
              if (leaf.color) leaf.color->setValueOn(n);
              if (labels && std::abs(sdf) < label_band && std::abs(sdf) < best_abs[n]) {
                best_abs[n] = std::abs(sdf);
                best_segment[n] = segment;
              }
            });
      }
      if (!labels) continue;
      const std::int32_t* ids = leaf.instance->buffer().data();
      for (int n = 0; n < kLeafVoxels; ++n) {
        if (best_abs[n] == std::numeric_limits<float>::infinity()) continue;
        result.voxel_segment[li * kLeafVoxels + n] = best_segment[n];
        if (best_segment[n] >= 0)
          result.labelled[li * kMaskWords + (n >> 6)] |= std::uint64_t{1} << (n & 63);
        tallies->record(*tally, o.x() + (n >> 6), o.y() + ((n >> 3) & 7), o.z() + (n & 7), ids[n],
                        best_segment[n]);
      }
    }
  });
  if (labels) result.contingency = tallies->merge(vs);
  return result;
}

}  // namespace pvdb
