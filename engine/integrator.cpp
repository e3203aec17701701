#include "engine/integrator.h"

#include <openvdb/tree/LeafManager.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
#include <optional>
#include <unordered_map>

#include "engine/leaf_cells.h"

namespace pvdb {

namespace {

using openvdb::Coord;

using detail::cell_of_key;
using detail::CellCollector;
using detail::kLeafDim;
using detail::kLeafVoxels;
using detail::leaf_of;
using detail::origin_of_cell;
using detail::walk_leaf_cells;

struct Camera {
  Eigen::Matrix3d R;  // camera-to-world rotation
  Eigen::Vector3d t;  // camera centre in world
  explicit Camera(const Eigen::Matrix4d& T) : R(T.topLeftCorner<3, 3>()), t(T.topRightCorner<3, 1>()) {}
};

}  // namespace

std::vector<Coord> band_leaf_origins(const DepthFrame& frame, const MapGrids& grids,
                                     const IntegrationOptions& options) {
  const double vs = grids.settings.voxel_size;
  const double trunc = grids.settings.truncation;
  const Camera cam(frame.camera_to_world);
  const Intrinsics& k = frame.k;
  const Eigen::Vector3d origin_q = cam.t / vs;
  tbb::enumerable_thread_specific<CellCollector> collectors;
  // Work in blocks of kBlock x kBlock pixels. A block whose depths lie within one truncation of
  // each other is covered at once: every leaf cell touching the bounding box of its frustum
  // piece [min - truncation, max + truncation] (conservative; leaves that stay empty are pruned
  // after integration). Blocks straddling a depth edge fall back to one ray walk per pixel.
  constexpr int kBlock = 8;
  const int blocks_x = (frame.depth.cols + kBlock - 1) / kBlock;
  const int blocks_y = (frame.depth.rows + kBlock - 1) / kBlock;
  auto point_q = [&](double u, double v, double depth) {
    const Eigen::Vector3d ray((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
    return Eigen::Vector3d(origin_q + cam.R * ray * (depth / vs));
  };
  tbb::parallel_for(tbb::blocked_range<int>(0, blocks_x * blocks_y), [&](const auto& range) {
    CellCollector& out = collectors.local();
    auto exists = grids.tsdf->getConstAccessor();
    for (int b = range.begin(); b != range.end(); ++b) {
      const int u0 = (b % blocks_x) * kBlock, v0 = (b / blocks_x) * kBlock;
      const int u1 = std::min(u0 + kBlock, frame.depth.cols), v1 = std::min(v0 + kBlock, frame.depth.rows);
      float dmin = std::numeric_limits<float>::max(), dmax = 0;
      for (int v = v0; v < v1; ++v) {
        const float* drow = frame.depth.ptr<float>(v);
        for (int u = u0; u < u1; ++u)
          if (drow[u] > 0) dmin = std::min(dmin, drow[u]), dmax = std::max(dmax, drow[u]);
      }
      if (dmax == 0) continue;
      if (dmax - dmin <= trunc) {
        const double near = std::max(dmin - trunc, 1e-3), far = dmax + trunc;
        Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::max());
        Eigen::Vector3d hi = -lo;
        for (double depth : {near, far})
          for (double cu : {u0 - 0.5, u1 - 0.5})
            for (double cv : {v0 - 0.5, v1 - 0.5}) {
              const Eigen::Vector3d q = point_q(cu, cv, depth);
              lo = lo.cwiseMin(q);
              hi = hi.cwiseMax(q);
            }
        // Voxel centres within half a voxel of the box may project into the block.
        const Coord cl = leaf_of(lo.array() - 0.5), ch = leaf_of(hi.array() + 0.5);
        for (int x = cl.x(); x <= ch.x(); ++x)
          for (int y = cl.y(); y <= ch.y(); ++y)
            for (int z = cl.z(); z <= ch.z(); ++z) out.add(Coord(x, y, z));
      } else {
        for (int v = v0; v < v1; ++v) {
          const float* drow = frame.depth.ptr<float>(v);
          for (int u = u0; u < u1; ++u) {
            const double d = drow[u];
            if (!(d > 0)) continue;
            const double near = std::max(d - trunc, 1e-3), far = d + trunc;
            const Eigen::Vector3d a = point_q(u, v, near), bq = point_q(u, v, far);
            // Voxel centres up to half a pixel off the ray project onto it: pad the segment's box
            // by that much (at most a few cells, the band being 2 truncations long).
            const double footprint = far / std::min(k.fx, k.fy);  // pixel width at the far end
            const double r = 0.5 * footprint / vs + 0.5;
            const Eigen::Vector3d lo = a.cwiseMin(bq).array() - r, hi = a.cwiseMax(bq).array() + r;
            const Coord cl = leaf_of(lo), ch = leaf_of(hi);
            for (int x = cl.x(); x <= ch.x(); ++x)
              for (int y = cl.y(); y <= ch.y(); ++y)
                for (int z = cl.z(); z <= ch.z(); ++z) out.add(Coord(x, y, z));
          }
        }
      }
      if (options.carve) {
        for (int v = v0; v < v1; v += options.carve_stride) {
          const float* drow = frame.depth.ptr<float>(v);
          for (int u = u0; u < u1; u += options.carve_stride) {
            const double near = drow[u] - trunc;
            if (!(near > trunc)) continue;
            walk_leaf_cells(origin_q, point_q(u, v, near), [&](const Coord& c) {
              if (exists.probeConstLeaf(origin_of_cell(c))) out.add(c);
            });
          }
        }
      }
    }
  });
  std::vector<CellCollector*> parts;
  for (auto& c : collectors) parts.push_back(&c);
  tbb::parallel_for(std::size_t{0}, parts.size(), [&](std::size_t i) { parts[i]->sort_unique(); });
  std::vector<std::uint64_t> keys;
  for (auto* p : parts) {
    const auto middle = keys.insert(keys.end(), p->keys.begin(), p->keys.end());
    std::inplace_merge(keys.begin(), middle, keys.end());
  }
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  std::vector<Coord> origins(keys.size());
  for (std::size_t i = 0; i < keys.size(); ++i) origins[i] = origin_of_cell(cell_of_key(keys[i]));
  return origins;
}

IntegrationResult integrate_depth(MapGrids& grids, const std::vector<LeafSet>& leaves,
                                  const DepthFrame& frame, const IntegrationOptions& options,
                                  const LabelPass* labels) {
  const float trunc = static_cast<float>(grids.settings.truncation);
  const float band = options.label_band > 0 ? options.label_band : trunc;
  const double vs = grids.settings.voxel_size;
  const Camera cam(frame.camera_to_world);
  const Eigen::Matrix3d Rt = cam.R.transpose();
  const Intrinsics k = frame.k;
  const bool with_color = grids.color && !frame.color.empty();
  const int width = frame.depth.cols, height = frame.depth.rows;
  const float max_weight = options.max_weight;
  // Camera-frame steps of one voxel along each index axis.
  const Eigen::Vector3d step_x = Rt.col(0) * vs, step_y = Rt.col(1) * vs, step_z = Rt.col(2) * vs;

  IntegrationResult result;
  if (labels) result.voxel_segment.assign(leaves.size() * kLeafVoxels, -1);
  std::optional<LabelTallies> tallies;
  if (labels) tallies.emplace(*labels);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const auto& range) {
    LabelTallies::Tally* tally = labels ? &tallies->local() : nullptr;
    for (std::size_t li = range.begin(); li != range.end(); ++li) {
      const LeafSet& leaf = leaves[li];
      const Coord o = leaf.tsdf->origin();
      const Eigen::Vector3d p0 = Rt * (Eigen::Vector3d(o.x(), o.y(), o.z()) * vs - cam.t);
      float* tsdf = leaf.tsdf->buffer().data();
      float* weight = leaf.weight->buffer().data();
      for (int x = 0; x < kLeafDim; ++x) {
        for (int y = 0; y < kLeafDim; ++y) {
          Eigen::Vector3d p = p0 + step_x * x + step_y * y;
          for (int z = 0; z < kLeafDim; ++z, p += step_z) {
            if (p.z() <= 1e-6) continue;
            const double fu = k.fx * p.x() / p.z() + k.cx, fv = k.fy * p.y() / p.z() + k.cy;
            if (!(fu >= -0.5 && fu < width - 0.5 && fv >= -0.5 && fv < height - 0.5)) continue;
            const int u = static_cast<int>(fu + 0.5), v = static_cast<int>(fv + 0.5);
            const float depth = frame.depth.at<float>(v, u);
            if (!(depth > 0)) continue;
            const float sdf = depth - static_cast<float>(p.z());
            if (sdf < -trunc || (!options.carve && sdf > trunc)) continue;
            const int n = (x << 6) | (y << 3) | z;
            const float obs = std::min(sdf, trunc);
            const float w_old = weight[n];
            const float w_new = w_old + 1.0f;
            tsdf[n] = (tsdf[n] * w_old + obs) / w_new;
            weight[n] = std::min(w_new, max_weight);
            leaf.tsdf->setValueOn(n);
            leaf.weight->setValueOn(n);
            leaf.instance->setValueOn(n);
            leaf.instance_weight->setValueOn(n);
            if (with_color) {
              const cv::Vec3b c = frame.color.at<cv::Vec3b>(v, u);
              openvdb::Vec3s& col = leaf.color->buffer().data()[n];
              col = (col * w_old + openvdb::Vec3s(c[0], c[1], c[2])) / w_new;
              leaf.color->setValueOn(n);
            }
            if (!labels || std::abs(sdf) >= band) continue;
            const int segment = labels->segment_index->at<int>(v, u);
            result.voxel_segment[li * kLeafVoxels + n] = segment;
            tallies->record(*tally, o.x() + x, o.y() + y, o.z() + z,
                            leaf.instance->buffer().data()[n], segment);
          }
        }
      }
    }
  });

  if (labels) result.contingency = tallies->merge(vs);
  return result;
}

void vote_once(std::int32_t& id, float& weight, std::int32_t observed, float w, VoteRule rule) {
  if (observed == id) {
    weight += w;
  } else if (weight >= w) {
    weight -= w;
  } else {
    weight = rule == VoteRule::kPaper ? w : w - weight;
    id = observed;
  }
}

std::vector<std::pair<std::int32_t, std::int64_t>> vote_instances(
    const std::vector<LeafSet>& leaves, const std::vector<std::int32_t>& voxel_segment,
    const std::vector<std::int32_t>& instance_of_segment, VoteWeight weighting, VoteRule rule) {
  using Changes = std::unordered_map<std::int32_t, std::int64_t>;
  tbb::enumerable_thread_specific<Changes> changes;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const auto& range) {
    Changes& local = changes.local();
    for (std::size_t li = range.begin(); li != range.end(); ++li) {
      std::int32_t* ids = leaves[li].instance->buffer().data();
      float* weights = leaves[li].instance_weight->buffer().data();
      const float* tsdf_weights = leaves[li].weight->buffer().data();
      const std::int32_t* segments = voxel_segment.data() + li * kLeafVoxels;
      for (int n = 0; n < kLeafVoxels; ++n) {
        if (segments[n] < 0) continue;
        const std::int32_t observed = instance_of_segment[segments[n]];
        if (observed == 0) continue;
        const std::int32_t before = ids[n];
        const float w = weighting == VoteWeight::kOne ? 1.0f : tsdf_weights[n];
        vote_once(ids[n], weights[n], observed, w, rule);
        if (ids[n] != before) {
          --local[before];
          ++local[ids[n]];
        }
      }
    }
  });
  std::map<std::int32_t, std::int64_t> total;  // integer sums: independent of the split
  for (const Changes& c : changes)
    for (const auto& [id, delta] : c) total[id] += delta;
  std::vector<std::pair<std::int32_t, std::int64_t>> out;
  for (const auto& [id, delta] : total)
    if (delta != 0 && id != 0) out.emplace_back(id, delta);
  return out;
}

std::int64_t relabel_instance(MapGrids& grids, std::int32_t from, std::int32_t into) {
  openvdb::tree::LeafManager<openvdb::Int32Tree> leaves(grids.instance->tree());
  std::atomic<std::int64_t> relabelled{0};
  leaves.foreach ([&](openvdb::Int32Tree::LeafNodeType& leaf, std::size_t) {
    std::int64_t here = 0;
    std::int32_t* ids = leaf.buffer().data();
    for (int n = 0; n < kLeafVoxels; ++n)
      if (ids[n] == from) {
        ids[n] = into;
        ++here;
      }
    relabelled += here;
  });
  return relabelled;
}

std::vector<std::int64_t> count_instance_voxels(const MapGrids& grids) {
  std::vector<std::int64_t> counts(1, 0);
  for (auto it = grids.instance->tree().cbeginValueOn(); it; ++it) {
    const std::int32_t id = *it;
    if (id <= 0) continue;
    if (static_cast<std::size_t>(id) >= counts.size()) counts.resize(id + 1, 0);
    counts[id] += static_cast<std::int64_t>(it.getVoxelCount());
  }
  return counts;
}

}  // namespace pvdb
