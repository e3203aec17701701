#include "engine/integrator.h"

#include <openvdb/tree/LeafManager.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
#include <unordered_map>

namespace pvdb {

namespace {

using openvdb::Coord;

constexpr int kLeafDim = 8;
constexpr int kLeafVoxels = 512;

struct Camera {
  Eigen::Matrix3d R;  // camera-to-world rotation
  Eigen::Vector3d t;  // camera centre in world
  explicit Camera(const Eigen::Matrix4d& T) : R(T.topLeftCorner<3, 3>()), t(T.topRightCorner<3, 1>()) {}
};

// Leaf cell containing the continuous voxel-index point q (voxel centres at integers).
Coord leaf_of(const Eigen::Vector3d& q) {
  return Coord(static_cast<int>(std::floor((q.x() + 0.5) / kLeafDim)),
               static_cast<int>(std::floor((q.y() + 0.5) / kLeafDim)),
               static_cast<int>(std::floor((q.z() + 0.5) / kLeafDim)));
}

Coord origin_of_cell(const Coord& cell) {
  return Coord(cell.x() * kLeafDim, cell.y() * kLeafDim, cell.z() * kLeafDim);
}

// Calls visit(cell) for every leaf cell the segment a->b (voxel-index space) passes through,
// in order (3D DDA over cells of kLeafDim voxels whose faces sit at k*8 - 0.5).
template <typename Visit>
void walk_leaf_cells(const Eigen::Vector3d& a, const Eigen::Vector3d& b, Visit&& visit) {
  const Eigen::Vector3d pa = (a.array() + 0.5) / kLeafDim, pb = (b.array() + 0.5) / kLeafDim;
  Coord cell(static_cast<int>(std::floor(pa.x())), static_cast<int>(std::floor(pa.y())),
             static_cast<int>(std::floor(pa.z())));
  const Coord last(static_cast<int>(std::floor(pb.x())), static_cast<int>(std::floor(pb.y())),
                   static_cast<int>(std::floor(pb.z())));
  const Eigen::Vector3d d = pb - pa;
  int step[3];
  double t_max[3], t_delta[3];
  for (int i = 0; i < 3; ++i) {
    step[i] = d[i] > 0 ? 1 : (d[i] < 0 ? -1 : 0);
    if (step[i] == 0) {
      t_max[i] = t_delta[i] = std::numeric_limits<double>::infinity();
    } else {
      const double boundary = step[i] > 0 ? cell[i] + 1.0 : static_cast<double>(cell[i]);
      t_max[i] = (boundary - pa[i]) / d[i];
      t_delta[i] = step[i] / d[i];
    }
  }
  const int max_steps = std::abs(last.x() - cell.x()) + std::abs(last.y() - cell.y()) +
                        std::abs(last.z() - cell.z());
  visit(cell);
  for (int s = 0; s < max_steps; ++s) {
    const int axis = t_max[0] < t_max[1] ? (t_max[0] < t_max[2] ? 0 : 2) : (t_max[1] < t_max[2] ? 1 : 2);
    if (t_max[axis] > 1.0) break;
    cell[axis] += step[axis];
    t_max[axis] += t_delta[axis];
    visit(cell);
  }
}

// Collects cells per thread, skipping immediate repeats (neighbouring pixels share leaves).
// Packs a leaf cell into an integer key that sorts like the cell's (x, y, z).
std::uint64_t cell_key(const Coord& c) {
  auto part = [](int v) { return static_cast<std::uint64_t>(v + (1 << 20)) & 0x1FFFFF; };
  return (part(c.x()) << 42) | (part(c.y()) << 21) | part(c.z());
}

Coord cell_of_key(std::uint64_t key) {
  auto part = [](std::uint64_t v) { return static_cast<int>(v & 0x1FFFFF) - (1 << 20); };
  return Coord(part(key >> 42), part(key >> 21), part(key));
}

struct CellCollector {
  std::vector<std::uint64_t> keys;
  std::uint64_t recent[4] = {~0ull, ~0ull, ~0ull, ~0ull};
  int next = 0;
  void add(const Coord& c) {
    const std::uint64_t key = cell_key(c);
    for (const auto r : recent)
      if (r == key) return;
    recent[next] = key;
    next = (next + 1) & 3;
    keys.push_back(key);
  }
  void sort_unique() {
    std::sort(keys.begin(), keys.end());
    keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  }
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

namespace {

struct PairKey {
  static std::uint64_t make(int detection, std::int32_t instance) {
    return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(detection)) << 32) |
           static_cast<std::uint32_t>(instance);
  }
};

struct Tally {
  std::unordered_map<std::uint64_t, std::int64_t> joint;  // (detection, instance) -> voxels
  std::unordered_map<std::int32_t, std::int64_t> target;  // thing instance -> visible voxels
  std::unordered_map<std::int32_t, std::int64_t> target_labelled;  // ... seen at a labelled pixel
  std::vector<std::int64_t> detection_size;
  std::vector<std::int64_t> detection_mapped;  // detection voxels already carrying an instance
  std::vector<association::Moments> detection_moments;
  std::unordered_map<std::int32_t, association::Moments> target_moments;
};

}  // namespace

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
  const int num_det = labels ? labels->num_detections : 0;
  tbb::enumerable_thread_specific<Tally> tallies([&] {
    Tally t;
    t.detection_size.assign(num_det, 0);
    t.detection_mapped.assign(num_det, 0);
    if (labels && labels->moments) t.detection_moments.assign(num_det, {});
    return t;
  });

  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const auto& range) {
    Tally* tally = labels ? &tallies.local() : nullptr;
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
            const std::int32_t current = leaf.instance->buffer().data()[n];
            const bool current_is_thing =
                current > 0 && current < static_cast<std::int32_t>(labels->is_thing_instance->size()) &&
                (*labels->is_thing_instance)[current];
            const Coord ijk = o + Coord(x, y, z);
            if (current_is_thing) {
              ++tally->target[current];
              if (segment >= 0) ++tally->target_labelled[current];
              if (labels->moments) tally->target_moments[current].add(ijk.x(), ijk.y(), ijk.z());
            }
            const int det = segment >= 0 ? labels->detection_of_segment[segment] : -1;
            if (det < 0) continue;
            ++tally->detection_size[det];
            if (current != 0) ++tally->detection_mapped[det];
            if (labels->moments) tally->detection_moments[det].add(ijk.x(), ijk.y(), ijk.z());
            if (current_is_thing) ++tally->joint[PairKey::make(det, current)];
          }
        }
      }
    }
  });

  if (!labels) return result;
  // Merge the per-thread tallies; integer sums (moments hold integer voxel coordinates, exact in
  // double) make the merged table independent of how the work was split.
  association::Contingency& c = result.contingency;
  c.num_detections = num_det;
  c.detection_size.assign(num_det, 0);
  c.detection_mapped.assign(num_det, 0);
  if (labels->moments) c.detection_moments.assign(num_det, {});
  std::unordered_map<std::uint64_t, std::int64_t> joint;
  std::unordered_map<std::int32_t, std::int64_t> target, target_labelled;
  std::unordered_map<std::int32_t, association::Moments> target_moments;
  for (auto& t : tallies) {
    for (int d = 0; d < num_det; ++d) {
      c.detection_size[d] += t.detection_size[d];
      c.detection_mapped[d] += t.detection_mapped[d];
    }
    if (labels->moments)
      for (int d = 0; d < num_det; ++d) c.detection_moments[d].merge(t.detection_moments[d]);
    for (auto& [key, count] : t.joint) joint[key] += count;
    for (auto& [id, count] : t.target) target[id] += count;
    for (auto& [id, count] : t.target_labelled) target_labelled[id] += count;
    for (auto& [id, m] : t.target_moments) target_moments[id].merge(m);
  }
  for (auto& [key, count] : joint) c.targets.push_back(static_cast<std::int32_t>(key & 0xFFFFFFFFu));
  std::sort(c.targets.begin(), c.targets.end());
  c.targets.erase(std::unique(c.targets.begin(), c.targets.end()), c.targets.end());
  c.joint.assign(static_cast<std::size_t>(num_det) * c.targets.size(), 0);
  for (auto& [key, count] : joint) {
    const int d = static_cast<int>(key >> 32);
    const auto id = static_cast<std::int32_t>(key & 0xFFFFFFFFu);
    const auto t = std::lower_bound(c.targets.begin(), c.targets.end(), id) - c.targets.begin();
    c.joint[static_cast<std::size_t>(d) * c.targets.size() + t] = count;
  }
  for (auto id : c.targets) {
    c.target_size.push_back(target[id]);
    c.target_labelled.push_back(target_labelled[id]);
    if (labels->moments) c.target_moments.push_back(target_moments[id]);
  }
  if (labels->moments) {
    // Voxel index -> metres.
    auto to_metres = [vs](association::Moments& m) {
      for (auto& s : m.sum) s *= vs;
      for (auto& s : m.sum_outer) s *= vs * vs;
    };
    for (auto& m : c.detection_moments) to_metres(m);
    for (auto& m : c.target_moments) to_metres(m);
  }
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
