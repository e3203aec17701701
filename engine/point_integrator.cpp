#include "engine/point_integrator.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

#include "engine/leaf_cells.h"

namespace pvdb {

namespace {

using detail::kLeafDim;
using detail::kLeafVoxels;
using openvdb::Coord;

// Points per band task and elements per radix-sort block: fixed, so the pairs and their order
// come out the same for any thread count.
constexpr std::size_t kChunk = 2048;
constexpr std::size_t kBlock = std::size_t{1} << 15;
constexpr int kDigitBits = 11;
constexpr std::size_t kDigits = std::size_t{1} << kDigitBits;
constexpr std::size_t kPrefetch = 8;  // pairs ahead of the one being applied

// The voxel (0 .. 7) of a leaf at offset x (voxels) from its lower faces; floor without libm.
inline int leaf_voxel(double x) {
  const int i = static_cast<int>(x);
  return std::clamp(i - (x < i ? 1 : 0), 0, kLeafDim - 1);
}

int bits_for(std::uint64_t values) {  // bits that hold 0 .. values - 1
  int bits = 0;
  while (bits < 64 && (std::uint64_t{1} << bits) < values) ++bits;
  return bits;
}

// Sorts `a` by bits [low, low + bits) of each element, stably (LSD radix, kDigitBits a pass,
// parallel over fixed blocks); `tmp` and `hist` are scratch. The result ends up in `a`.
void radix_sort(std::vector<std::uint64_t>& a, std::vector<std::uint64_t>& tmp,
                std::vector<std::uint32_t>& hist, int low, int bits) {
  const std::size_t n = a.size();
  const std::size_t blocks = (n + kBlock - 1) / kBlock;
  tmp.resize(n);
  hist.resize(blocks * kDigits);
  for (int shift = low; shift < low + bits; shift += kDigitBits) {
    const std::uint64_t mask = (std::uint64_t{1} << std::min(kDigitBits, low + bits - shift)) - 1;
    tbb::parallel_for(std::size_t{0}, blocks, [&](std::size_t b) {
      std::uint32_t* h = hist.data() + b * kDigits;
      std::fill_n(h, kDigits, 0u);
      for (std::size_t i = b * kBlock; i < std::min(n, (b + 1) * kBlock); ++i)
        ++h[(a[i] >> shift) & mask];
    });
    std::uint32_t running = 0;  // offsets: digit-major, block-minor, so the sort is stable
    for (std::size_t d = 0; d <= mask; ++d)
      for (std::size_t b = 0; b < blocks; ++b) {
        const std::uint32_t count = hist[b * kDigits + d];
        hist[b * kDigits + d] = running;
        running += count;
      }
    tbb::parallel_for(std::size_t{0}, blocks, [&](std::size_t b) {
      std::uint32_t* h = hist.data() + b * kDigits;
      for (std::size_t i = b * kBlock; i < std::min(n, (b + 1) * kBlock); ++i)
        tmp[h[(a[i] >> shift) & mask]++] = a[i];
    });
    a.swap(tmp);
  }
}

// The frame's leaf cells, packed: (x, y, z) relative to the lowest cell, bit fields that sort like
// the cell's coordinates, above `point_bits` bits of point index.
struct CellPacking {
  Coord lowest;
  int y_bits = 0, z_bits = 0, key_bits = 0, point_bits = 0;
  std::uint64_t pack(const Coord& c, std::uint32_t point) const {
    const auto x = static_cast<std::uint64_t>(c.x() - lowest.x());
    const auto y = static_cast<std::uint64_t>(c.y() - lowest.y());
    const auto z = static_cast<std::uint64_t>(c.z() - lowest.z());
    return (((((x << y_bits) | y) << z_bits) | z) << point_bits) | point;
  }
  Coord cell(std::uint64_t key) const {  // key = pair >> point_bits
    const std::uint64_t z = key & ((std::uint64_t{1} << z_bits) - 1);
    const std::uint64_t y = (key >> z_bits) & ((std::uint64_t{1} << y_bits) - 1);
    const std::uint64_t x = key >> (z_bits + y_bits);
    return Coord(lowest.x() + static_cast<int>(x), lowest.y() + static_cast<int>(y),
                 lowest.z() + static_cast<int>(z));
  }
};

// The box (min, max corners) of `points` and `seed`, in their units.
using Box = std::pair<Eigen::Vector3d, Eigen::Vector3d>;
Box bounding_box(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& seed) {
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, points.size(), kChunk), Box{seed, seed},
      [&](const tbb::blocked_range<std::size_t>& r, Box b) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
          b.first = b.first.cwiseMin(points[i]);
          b.second = b.second.cwiseMax(points[i]);
        }
        return b;
      },
      [](const Box& a, const Box& b) {
        return Box{a.first.cwiseMin(b.first), a.second.cwiseMax(b.second)};
      });
}

// The packing for every cell within reach of the frame: the sensor, and each point + truncation.
CellPacking packing_of(const PointFrame& frame, double vs, double trunc_q) {
  // Division by vs > 0 is monotone, so the box in voxel units is the metric box divided.
  const Box metres = bounding_box(frame.points, frame.origin);
  const Box box{metres.first / vs, metres.second / vs};
  const Eigen::Vector3d margin = Eigen::Vector3d::Constant(trunc_q + 1);
  const Coord lo = detail::leaf_of(box.first - margin), hi = detail::leaf_of(box.second + margin);
  CellPacking p;
  p.lowest = lo;
  const int x_bits = bits_for(static_cast<std::uint64_t>(hi.x() - lo.x()) + 1);
  p.y_bits = bits_for(static_cast<std::uint64_t>(hi.y() - lo.y()) + 1);
  p.z_bits = bits_for(static_cast<std::uint64_t>(hi.z() - lo.z()) + 1);
  p.key_bits = x_bits + p.y_bits + p.z_bits;
  p.point_bits = bits_for(frame.points.size());
  if (p.key_bits + p.point_bits > 64)
    throw std::invalid_argument("point frame spans too many leaves (" + std::to_string(p.key_bits) +
                                " key bits)");
  return p;
}

// What pass 1 needs of the frame and the options, in voxel units where not said.
struct PassConstants {
  double org[3];  // sensor origin
  double vs, trunc_q;
  float trunc, label_band, epsilon, max_weight;  // metres (weights: counts)
  bool carve;
  PointWeighting weighting;
};

// A frame's observations of one leaf, per voxel: sums of w and w * sdf, which voxels have any,
// and the segment of the point nearest to the surface. Entries are reset as they are applied.
struct LeafSums {
  float w[kLeafVoxels], wsdf[kLeafVoxels], best_abs[kLeafVoxels];
  std::int32_t best_segment[kLeafVoxels];
  std::uint64_t touched[kMaskWords];
  LeafSums() {
    std::fill_n(w, kLeafVoxels, 0.0f);
    std::fill_n(wsdf, kLeafVoxels, 0.0f);
    std::fill_n(best_abs, kLeafVoxels, std::numeric_limits<float>::infinity());
    std::fill_n(touched, kMaskWords, 0);
  }
};

// Adds one ray's observations of the voxels of the leaf at `o` to `sums`: the part of its segment
// inside the leaf's box, walked voxel by voxel (3D DDA), the sdf of each voxel centre kept up
// along the walk. Templated on the options the inner loop tests.
template <bool kCarve, bool kConstant, bool kLabels>
void add_ray(const PassConstants& c, const Coord& o, const PointRay& r, std::int32_t segment,
             LeafSums& sums) {
  const double lo[3] = {o.x() - 0.5, o.y() - 0.5, o.z() - 0.5};
  double t_in = kCarve ? 0.0 : std::max(r.range - c.trunc_q, 0.0), t_out = r.range + c.trunc_q;
  for (int a = 0; a < 3; ++a) {  // slab clipping
    if (std::isinf(r.inv[a])) {
      if (c.org[a] < lo[a] || c.org[a] > lo[a] + kLeafDim) return;
      continue;
    }
    double t0 = (lo[a] - c.org[a]) * r.inv[a], t1 = (lo[a] + kLeafDim - c.org[a]) * r.inv[a];
    if (t0 > t1) std::swap(t0, t1);
    t_in = std::max(t_in, t0);
    t_out = std::min(t_out, t1);
  }
  if (t_in > t_out) return;
  int cell[3], step[3], n_step[3];
  double t_max[3], t_delta[3], along = 0;
  for (int a = 0; a < 3; ++a) {
    cell[a] = leaf_voxel(c.org[a] + r.dir[a] * t_in - lo[a]);
    // An axis the ray runs parallel to (|dir| < 1e-12: inv is +inf whatever dir's sign) is never
    // stepped: a step would put its next face at -inf, and the walk at NaN.
    step[a] = std::isinf(r.inv[a]) ? 0 : (r.dir[a] > 0 ? 1 : -1);
    n_step[a] = step[a] * (1 << (6 - 3 * a));  // voxel index n = 64 x + 8 y + z
    t_delta[a] = std::abs(r.inv[a]);
    t_max[a] = step[a] == 0 ? std::numeric_limits<double>::infinity()
                            : (lo[a] + cell[a] + (step[a] > 0 ? 1.0 : 0.0) - c.org[a]) * r.inv[a];
    along += (lo[a] + 0.5 + cell[a] - c.org[a]) * r.dir[a];
  }
  // The walk's state in scalars, so that it stays in registers: stepping along axis a moves the
  // voxel centre |dir[a]| further along the ray.
  double tx = t_max[0], ty = t_max[1], tz = t_max[2];
  const double dx = t_delta[0], dy = t_delta[1], dz = t_delta[2];
  const double ax = std::abs(r.dir[0]), ay = std::abs(r.dir[1]), az = std::abs(r.dir[2]);
  // Cells as offsets that leave [0, 8) when negative or >= 8: one mask test for all three.
  int cx = cell[0], cy = cell[1], cz = cell[2];
  double sdf_q = r.range - along;
  int n = (cx << 6) | (cy << 3) | cz;
  const float trunc = c.trunc;
  for (;;) {
    const float sdf = static_cast<float>(sdf_q * c.vs);
    if (sdf >= -trunc && (kCarve || sdf <= trunc)) {
      const float w =
          (kConstant ? 1.0f : point_weight(c.weighting, sdf, trunc, c.epsilon)) * r.weight;
      if (kConstant || w > 0) {
        sums.w[n] += w;
        sums.wsdf[n] += w * std::min(sdf, trunc);
        sums.touched[n >> 6] |= std::uint64_t{1} << (n & 63);
        if (kLabels && std::abs(sdf) < c.label_band && std::abs(sdf) < sums.best_abs[n]) {
          sums.best_abs[n] = std::abs(sdf);
          sums.best_segment[n] = segment;
        }
      }
    }
    // The axis of the nearest face (x before y before z on ties), by selects; gcc compiles them
    // to jumps, which a leaf's few steps predict well (arithmetic on 0/1 flags was slower).
    const bool y_first = ty < tx;
    const double t01 = y_first ? ty : tx;
    const bool go_z = tz < t01;
    if ((go_z ? tz : t01) > t_out) return;
    const bool go_y = y_first && !go_z, go_x = !y_first && !go_z;
    tx += go_x ? dx : 0.0;
    ty += go_y ? dy : 0.0;
    tz += go_z ? dz : 0.0;
    cx += go_x ? step[0] : 0;
    cy += go_y ? step[1] : 0;
    cz += go_z ? step[2] : 0;
    if ((cx | cy | cz) & ~(kLeafDim - 1)) return;
    n += go_x ? n_step[0] : (go_y ? n_step[1] : n_step[2]);
    sdf_q -= go_x ? ax : (go_y ? ay : az);
  }
}

// Every pair of leaf `li`: its rays' observations summed into `sums`.
template <bool kCarve, bool kConstant, bool kLabels>
void add_leaf_rays(const PassConstants& c, const PointBand& band, std::size_t li, const Coord& o,
                   const PointLabelPass* labels, LeafSums& sums) {
  const std::uint32_t end = band.first[li + 1];
  for (std::uint32_t k = band.first[li]; k < end; ++k) {
    // A leaf's points are far apart in the scan's order: fetch the rays a few pairs ahead.
    if (k + kPrefetch < band.points.size())
      __builtin_prefetch(&band.rays[band.points[k + kPrefetch]]);
    const std::uint32_t i = band.points[k];
    add_ray<kCarve, kConstant, kLabels>(c, o, band.rays[i],
                                        kLabels ? (*labels->segment_of_point)[i] : -1, sums);
  }
}

using AddLeafRays = void (*)(const PassConstants&, const PointBand&, std::size_t, const Coord&,
                             const PointLabelPass*, LeafSums&);

template <bool kCarve, bool kConstant>
AddLeafRays pick(bool with_labels) {
  return with_labels ? &add_leaf_rays<kCarve, kConstant, true>
                     : &add_leaf_rays<kCarve, kConstant, false>;
}

AddLeafRays pick(bool carve, bool constant, bool with_labels) {
  if (carve) return constant ? pick<true, true>(with_labels) : pick<true, false>(with_labels);
  return constant ? pick<false, true>(with_labels) : pick<false, false>(with_labels);
}

}  // namespace

float point_weight(PointWeighting weighting, float sdf, float truncation, float epsilon) {
  if (weighting == PointWeighting::kConstant || sdf >= -epsilon || truncation <= epsilon)
    return 1.0f;
  return std::max(0.0f, (truncation + sdf) / (truncation - epsilon));
}

void merge_points(PointFrame& frame, std::vector<std::int32_t>* segments, double voxel_size,
                  PointMergeScratch& scratch) {
  const std::size_t n = frame.points.size();
  if (n < 2) return;
  // The voxel of each point (centres at integer index coordinates), packed above its index; the
  // voxels' box from the points' box (rounding is monotone).
  const double inv_vs = 1 / voxel_size;
  auto index = [](double x) {  // floor(x + 0.5) without libm
    const double y = x + 0.5;
    const int i = static_cast<int>(y);
    return i - (y < i ? 1 : 0);
  };
  auto voxel_of = [&](const Eigen::Vector3d& p) {
    return Eigen::Vector3i(index(p.x() * inv_vs), index(p.y() * inv_vs), index(p.z() * inv_vs));
  };
  const Box box = bounding_box(frame.points, frame.points[0]);
  constexpr double kIndexLimit = 1 << 30;  // voxel indices stay far from int's range
  if (box.first.cwiseAbs().maxCoeff() * inv_vs > kIndexLimit ||
      box.second.cwiseAbs().maxCoeff() * inv_vs > kIndexLimit)
    return;
  const Eigen::Vector3i lo = voxel_of(box.first), hi = voxel_of(box.second);
  int bits[3];
  for (int a = 0; a < 3; ++a) bits[a] = bits_for(static_cast<std::uint64_t>(hi[a] - lo[a]) + 1);
  const int point_bits = bits_for(n), key_bits = bits[0] + bits[1] + bits[2];
  if (key_bits + point_bits > 64) return;
  std::vector<std::uint64_t>& keys = scratch.keys;
  keys.resize(n);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kChunk), [&](const auto& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const Eigen::Vector3i v = voxel_of(frame.points[i]) - lo;
      const auto key =
          (((static_cast<std::uint64_t>(v.x()) << bits[1]) | v.y()) << bits[2]) | v.z();
      keys[i] = (key << point_bits) | i;
    }
  });
  radix_sort(keys, scratch.sorted, scratch.histograms, point_bits, key_bits);

  // Groups of one voxel (and one segment), summed in point order, in chunks that start where a
  // voxel does: fixed by the data, so the result does not depend on the thread count.
  const std::uint64_t point_mask = (std::uint64_t{1} << point_bits) - 1;
  const std::size_t chunks = (n + kChunk - 1) / kChunk;
  auto chunk_start = [&](std::size_t c) {
    std::size_t k = std::min(n, c * kChunk);
    while (k > 0 && k < n && (keys[k] >> point_bits) == (keys[k - 1] >> point_bits)) ++k;
    return k;
  };
  // One chunk's voxels in order: add_point(k) for each of a voxel's keys, then end_voxel().
  auto for_voxels = [&](std::size_t c, auto&& add_point, auto&& end_voxel) {
    const std::size_t end = chunk_start(c + 1);
    for (std::size_t k = chunk_start(c); k < end;) {
      const std::uint64_t voxel = keys[k] >> point_bits;
      for (; k < end && (keys[k] >> point_bits) == voxel; ++k) add_point(k);
      end_voxel();
    }
  };
  // Pass 1 counts each chunk's merged points (a voxel's distinct segments), pass 2 writes them.
  std::vector<std::size_t>& offsets = scratch.offsets;
  offsets.assign(chunks + 1, 0);
  tbb::parallel_for(std::size_t{0}, chunks, [&](std::size_t c) {
    std::size_t count = 0;
    std::vector<std::int32_t> seen;
    for_voxels(
        c,
        [&](std::size_t k) {
          const std::int32_t s = segments ? (*segments)[keys[k] & point_mask] : -1;
          if (std::find(seen.begin(), seen.end(), s) == seen.end()) seen.push_back(s);
        },
        [&] {
          count += seen.size();
          seen.clear();
        });
    offsets[c + 1] = count;
  });
  for (std::size_t c = 0; c < chunks; ++c) offsets[c + 1] += offsets[c];
  const std::size_t merged = offsets[chunks];
  scratch.points.resize(merged);
  scratch.weights.resize(merged);
  scratch.segments.resize(merged);
  tbb::parallel_for(std::size_t{0}, chunks, [&](std::size_t c) {
    std::size_t group = offsets[c], next = offsets[c];  // the voxel's first merged point, the next
    for_voxels(
        c,
        [&](std::size_t k) {
          // The points come in voxel order, far apart in the scan: fetch them a few keys ahead.
          if (k + kPrefetch < n)
            __builtin_prefetch(&frame.points[keys[k + kPrefetch] & point_mask]);
          const auto i = static_cast<std::size_t>(keys[k] & point_mask);
          const std::int32_t s = segments ? (*segments)[i] : -1;
          std::size_t j = group;  // the voxel's few segments, in order of their first point
          while (j < next && scratch.segments[j] != s) ++j;
          if (j == next) {
            scratch.points[j] = Eigen::Vector3d::Zero();
            scratch.weights[j] = 0.0f;
            scratch.segments[j] = s;
            ++next;
          }
          scratch.points[j] += frame.points[i];
          scratch.weights[j] += 1.0f;
        },
        [&] {
          for (; group < next; ++group) scratch.points[group] /= scratch.weights[group];
        });
  });
  // The merged frame takes the scratch's vectors; the scratch keeps the old ones' memory.
  frame.points.swap(scratch.points);
  frame.weights.swap(scratch.weights);
  if (segments) segments->swap(scratch.segments);
}

void point_band(const PointFrame& frame, const MapGrids& grids,
                const PointIntegrationOptions& options, PointBand& band) {
  const double vs = grids.settings.voxel_size;
  const double trunc_q = grids.settings.truncation / vs;
  const Eigen::Vector3d origin_q = frame.origin / vs;
  const std::size_t n = frame.points.size();
  const std::size_t chunks = (n + kChunk - 1) / kChunk;
  const CellPacking packing = packing_of(frame, vs, trunc_q);
  band.rays.resize(n);
  if (band.chunk_pairs.size() < chunks) band.chunk_pairs.resize(chunks);
  tbb::parallel_for(std::size_t{0}, chunks, [&](std::size_t c) {
    std::vector<std::uint64_t>& out = band.chunk_pairs[c];
    out.clear();
    auto exists = grids.tsdf->getConstAccessor();
    for (std::size_t i = c * kChunk; i < std::min(n, (c + 1) * kChunk); ++i) {
      const auto point = static_cast<std::uint32_t>(i);
      const Eigen::Vector3d v = frame.points[i] / vs - origin_q;
      const double range = v.norm();
      const Eigen::Vector3d dir = v / range;
      PointRay& ray = band.rays[i];
      for (int a = 0; a < 3; ++a) {
        ray.dir[a] = dir[a];
        ray.inv[a] =
            std::abs(dir[a]) < 1e-12 ? std::numeric_limits<double>::infinity() : 1 / dir[a];
      }
      ray.range = range;
      ray.weight = frame.weights.empty() ? 1.0f : frame.weights[i];
      const double near = std::max(range - trunc_q, 0.0);
      const Eigen::Vector3d a = origin_q + dir * near, b = origin_q + dir * (range + trunc_q);
      detail::walk_leaf_cells(a, b,
                              [&](const Coord& cell) { out.push_back(packing.pack(cell, point)); });
      if (options.carve && near > 0) {
        detail::walk_leaf_cells(origin_q, a, [&](const Coord& cell) {
          if (exists.probeConstLeaf(detail::origin_of_cell(cell)))
            out.push_back(packing.pack(cell, point));
        });
      }
    }
  });
  std::vector<std::size_t> offset(chunks + 1, 0);
  for (std::size_t c = 0; c < chunks; ++c) offset[c + 1] = offset[c] + band.chunk_pairs[c].size();
  band.pairs.resize(offset[chunks]);
  tbb::parallel_for(std::size_t{0}, chunks, [&](std::size_t c) {
    std::copy(band.chunk_pairs[c].begin(), band.chunk_pairs[c].end(),
              band.pairs.begin() + static_cast<std::ptrdiff_t>(offset[c]));
  });
  // The pairs are in point order, so a stable sort by leaf leaves each leaf's points ascending;
  // a point's carving walk can repeat a leaf of its band walk, next to it after the sort.
  radix_sort(band.pairs, band.sorted, band.histograms, packing.point_bits, packing.key_bits);
  band.pairs.erase(std::unique(band.pairs.begin(), band.pairs.end()), band.pairs.end());
  band.origins.clear();
  band.first.clear();
  band.points.resize(band.pairs.size());
  const std::uint64_t point_mask = (std::uint64_t{1} << packing.point_bits) - 1;
  for (std::size_t k = 0; k < band.pairs.size(); ++k) {
    const std::uint64_t key = band.pairs[k] >> packing.point_bits;
    if (k == 0 || key != band.pairs[k - 1] >> packing.point_bits) {
      band.origins.push_back(detail::origin_of_cell(packing.cell(key)));
      band.first.push_back(static_cast<std::uint32_t>(k));
    }
    band.points[k] = static_cast<std::uint32_t>(band.pairs[k] & point_mask);
  }
  band.first.push_back(static_cast<std::uint32_t>(band.pairs.size()));
}

IntegrationResult integrate_points(MapGrids& grids, const std::vector<LeafSet>& leaves,
                                   const PointBand& band, const PointFrame& frame,
                                   const PointIntegrationOptions& options,
                                   const PointLabelPass* labels, SegmentBuffer recycled) {
  const double vs = grids.settings.voxel_size;
  PassConstants constants;
  constants.vs = vs;
  constants.trunc = static_cast<float>(grids.settings.truncation);
  constants.label_band = options.label_band > 0 ? options.label_band : constants.trunc;
  constants.trunc_q = constants.trunc / vs;
  constants.epsilon = static_cast<float>(vs);
  for (int a = 0; a < 3; ++a) constants.org[a] = frame.origin[a] / vs;
  constants.max_weight = options.max_weight;
  constants.carve = options.carve;
  constants.weighting = options.weighting;

  IntegrationResult result;
  if (labels) {
    // Every entry is written below, by the thread that owns its leaf.
    result.voxel_segment = std::move(recycled);
    result.voxel_segment.resize(leaves.size() * kLeafVoxels);
    result.labelled.resize(leaves.size() * kMaskWords);
  }
  std::optional<LabelTallies> tallies;
  if (labels) tallies.emplace(*labels);
  const AddLeafRays add =
      pick(options.carve, options.weighting == PointWeighting::kConstant, labels != nullptr);
  std::atomic<std::size_t> newly_observed{0};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const auto& range) {
    const PassConstants c = constants;
    LabelTallies::Tally* tally = labels ? &tallies->local() : nullptr;
    LeafSums sums;
    std::size_t activated = 0;
    for (std::size_t li = range.begin(); li != range.end(); ++li) {
      const LeafSet& leaf = leaves[li];
      const Coord o = leaf.tsdf->origin();
      add(c, band, li, o, labels, sums);
      float* tsdf = leaf.tsdf->buffer().data();
      float* weight = leaf.weight->buffer().data();
      std::int32_t* segments = nullptr;
      std::uint64_t* labelled = nullptr;
      const std::int32_t* ids = leaf.instance->buffer().data();
      const float* id_weights = leaf.instance_weight->buffer().data();
      if (labels) {
        segments = result.voxel_segment.data() + li * kLeafVoxels;
        labelled = result.labelled.data() + li * kMaskWords;
        std::fill_n(segments, kLeafVoxels, -1);
        std::fill_n(labelled, kMaskWords, 0);
      }
      // One update per voxel: the weighted mean of this frame's observations joins the old value.
      for (int word = 0; word < kMaskWords; ++word) {
        for (std::uint64_t bits = sums.touched[word]; bits; bits &= bits - 1) {
          const int n = (word << 6) | __builtin_ctzll(bits);
          const float w_old = weight[n];
          const float w_new = w_old + sums.w[n];
          tsdf[n] = (tsdf[n] * w_old + sums.wsdf[n]) / w_new;
          weight[n] = std::min(w_new, c.max_weight);
          sums.w[n] = sums.wsdf[n] = 0.0f;
          if (!labels || sums.best_abs[n] == std::numeric_limits<float>::infinity()) continue;
          segments[n] = sums.best_segment[n];
          if (sums.best_segment[n] >= 0) labelled[word] |= std::uint64_t{1} << (n & 63);
          tallies->record(*tally, o.x() + (n >> 6), o.y() + ((n >> 3) & 7), o.z() + (n & 7), ids[n],
                          id_weights[n], sums.best_segment[n]);
          sums.best_abs[n] = std::numeric_limits<float>::infinity();
        }
      }
      activated += mark_observed(leaf, sums.touched, true);
      std::fill_n(sums.touched, kMaskWords, 0);
    }
    newly_observed += activated;
  });
  result.newly_observed = newly_observed;
  if (labels) result.contingency = tallies->merge(vs);
  return result;
}

}  // namespace pvdb
