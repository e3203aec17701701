#include "engine/integrator.h"

#include <openvdb/tree/LeafManager.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
#include <optional>

#include "engine/column_projection.h"
#include "engine/leaf_cells.h"

namespace pvdb {

namespace {

using openvdb::Coord;

using detail::cell_key;
using detail::cell_of_key;
using detail::CellCollector;
using detail::kLeafDim;
using detail::kLeafVoxels;
using detail::origin_of_cell;
using detail::VoxelProjection;
using detail::walk_leaf_cells;

struct Camera {
  Eigen::Matrix3d R;  // camera-to-world rotation
  Eigen::Vector3d t;  // camera centre in world
  explicit Camera(const Eigen::Matrix4d& T) : R(T.topLeftCorner<3, 3>()), t(T.topRightCorner<3, 1>()) {}
};

}  // namespace

namespace {

// One level of a DepthPyramid: row-major min and max of the valid depths in each tile (+inf,
// -inf: none).
struct PyramidLevel {
  int w = 0, h = 0;
  std::vector<float, DefaultInitAllocator<float>> lo, hi;
};

// Min and max of the valid depths (> 0) over square tiles of 2^L x 2^L pixels, level L >= 1
// (level 0 is the image itself), for conservative range queries. Built in `levels`, whose buffers
// a caller keeps across frames: allocated afresh, their first touch page-faulted every frame and
// cost more than the min / max itself.
class DepthPyramid {
 public:
  DepthPyramid(const cv::Mat& depth, std::vector<PyramidLevel>& levels)
      : depth_(depth), levels_(levels) {
    constexpr float inf = std::numeric_limits<float>::infinity();
    int w = depth.cols, h = depth.rows, count = 0;
    while (w > 1 || h > 1) {
      const int pw = w, ph = h;
      w = (w + 1) / 2, h = (h + 1) / 2;
      if (levels_.size() <= static_cast<std::size_t>(count)) levels_.emplace_back();
      PyramidLevel& next = levels_[count];
      next.w = w, next.h = h;
      next.lo.resize(std::size_t(w) * h), next.hi.resize(std::size_t(w) * h);  // unwritten
      const PyramidLevel* prev = count > 0 ? &levels_[count - 1] : nullptr;
      // Output rows are independent: in parallel for the large levels (the first reads every
      // pixel). Each row takes the min / max of its two input rows first (contiguous, so it
      // vectorises), then of each pair of columns.
      auto rows = [&](int v0, int v1) {
        std::vector<float> lo_pair(pw), hi_pair(pw);
        for (int v = v0; v < v1; ++v) {
          const int r0 = 2 * v, r1 = std::min(2 * v + 1, ph - 1);
          float* lo2 = lo_pair.data();
          float* hi2 = hi_pair.data();
          if (!prev) {
            // Invalid pixels (0, NaN, negative) count as +inf for the min and -inf for the max.
            const float* a = depth.ptr<float>(r0);
            const float* b = depth.ptr<float>(r1);
            // Each min right after its selects: GCC 12 vectorises this order, with and without
            // -fno-trapping-math, but not all four selects first under it.
            for (int c = 0; c < pw; ++c) {
              const float x = a[c], y = b[c];
              const float da = x > 0 ? x : inf, db = y > 0 ? y : inf;
              lo2[c] = db < da ? db : da;
              const float ea = x > 0 ? x : -inf, eb = y > 0 ? y : -inf;
              hi2[c] = eb > ea ? eb : ea;
            }
          } else {
            const float* la = prev->lo.data() + std::size_t(r0) * pw;
            const float* lb = prev->lo.data() + std::size_t(r1) * pw;
            const float* ha = prev->hi.data() + std::size_t(r0) * pw;
            const float* hb = prev->hi.data() + std::size_t(r1) * pw;
            for (int c = 0; c < pw; ++c) {
              lo2[c] = lb[c] < la[c] ? lb[c] : la[c];
              hi2[c] = hb[c] > ha[c] ? hb[c] : ha[c];
            }
          }
          float* lo = next.lo.data() + std::size_t(v) * w;
          float* hi = next.hi.data() + std::size_t(v) * w;
          const int full = pw / 2;  // full column pairs, then an odd last column
          for (int u = 0; u < full; ++u) {
            lo[u] = lo2[2 * u + 1] < lo2[2 * u] ? lo2[2 * u + 1] : lo2[2 * u];
            hi[u] = hi2[2 * u + 1] > hi2[2 * u] ? hi2[2 * u + 1] : hi2[2 * u];
          }
          if (full < w) lo[full] = lo2[pw - 1], hi[full] = hi2[pw - 1];
        }
      };
      if (std::size_t(w) * h >= 4096) {
        tbb::parallel_for(tbb::blocked_range<int>(0, h, 8),
                          [&](const tbb::blocked_range<int>& r) { rows(r.begin(), r.end()); });
      } else {
        rows(0, h);
      }
      ++count;
    }
    levels_.resize(count);
  }

  // Whether a valid depth in [lo, hi] may lie among the pixels [u0, u1] x [v0, v1] (inclusive,
  // inside the image): exact for a few pixels, else true when a tile overlapping the rectangle
  // has its depths' range meet [lo, hi].
  bool any_within(int u0, int v0, int u1, int v1, float lo, float hi) const {
    // The finest level where the rectangle spans at most 4 x 4 tiles: none finer than the one
    // where its larger side spans 2 to 3 tiles.
    const unsigned side = static_cast<unsigned>(std::max(u1 - u0, v1 - v0));
    int level = side <= 3 ? 0 : 30 - __builtin_clz(side);
    while ((u1 >> level) - (u0 >> level) > 3 || (v1 >> level) - (v0 >> level) > 3) ++level;
    if (level == 0) return pixels_within(u0, v0, u1, v1, lo, hi);
    const PyramidLevel& l = levels_[level - 1];
    const int first = u0 >> level, last = u1 >> level;
    for (int v = v0 >> level; v <= v1 >> level; ++v) {
      const float* row_lo = l.lo.data() + std::size_t(v) * l.w;
      const float* row_hi = l.hi.data() + std::size_t(v) * l.w;
      for (int u = first; u <= last; ++u)
        if (row_lo[u] <= hi && row_hi[u] >= lo) return true;
    }
    return false;
  }

  // The same, exact, pixel by pixel.
  bool pixels_within(int u0, int v0, int u1, int v1, float lo, float hi) const {
    for (int v = v0; v <= v1; ++v) {
      const float* row = depth_.ptr<float>(v);
      for (int u = u0; u <= u1; ++u)
        if (row[u] >= lo && row[u] <= hi && row[u] > 0) return true;
    }
    return false;
  }

  // Over the whole image.
  bool range(float& lo, float& hi) const {
    lo = std::numeric_limits<float>::infinity(), hi = -lo;
    if (levels_.empty()) {  // a single pixel
      if (depth_.total() == 1 && depth_.at<float>(0, 0) > 0) lo = hi = depth_.at<float>(0, 0);
    } else {
      lo = levels_.back().lo[0], hi = levels_.back().hi[0];
    }
    return lo <= hi;
  }

 private:
  const cv::Mat& depth_;
  std::vector<PyramidLevel>& levels_;  // levels_[i] holds level i + 1
};

// Whether an axis-aligned box of voxel centres can hold a voxel that pass 1 updates without
// carving: one that lies in front of the camera, projects onto a valid pixel and whose depth
// along the camera axis is within truncation of that pixel's depth. Conservative: the box is
// bounded by its axis-aligned box in camera space (the part at z >= the nearest band depth), whose
// projection bounds the pixels it can reach, whose z range bounds the depths; the test asks the
// pyramid for a depth within truncation of that range among those pixels. Margins cover the
// rounding of pass 1's arithmetic (float sdf, voxel positions stepped voxel by voxel).
class BandTest {
 public:
  BandTest(const DepthFrame& frame, double voxel_size, double truncation,
           const DepthPyramid& depths)
      : depths_(depths), k_(frame.k), width_(frame.depth.cols), height_(frame.depth.rows) {
    const Eigen::Matrix3d R = frame.camera_to_world.topLeftCorner<3, 3>();
    const Eigen::Vector3d t = frame.camera_to_world.topRightCorner<3, 1>();
    to_cam_ = R.transpose() * voxel_size;
    cam_offset_ = -R.transpose() * t;
    half_extent_ = to_cam_.cwiseAbs().rowwise().sum() / 2;  // of a box of 2 x 2 x 2 centres
    truncation_ = truncation + kDepthMargin;
    pixel_margin_ = 1e-3 + 5e-7 * std::max(width_, height_);
    float lo = 0, hi = 0;
    any_ = depths.range(lo, hi);
    z_lo_ = lo - truncation_, z_hi_ = hi + truncation_;
    z_clip_ = std::max(1e-6, z_lo_);
  }

  bool any() const { return any_; }

  // Camera-space corners of the image frustum between the nearest and farthest band depths.
  std::vector<Eigen::Vector3d> frustum_corners() const {
    std::vector<Eigen::Vector3d> out;
    for (double z : {z_clip_, z_hi_})
      for (double u : {-0.5, width_ - 0.5})
        for (double v : {-0.5, height_ - 0.5})
          out.emplace_back((u - k_.cx) / k_.fx * z, (v - k_.cy) / k_.fy * z, z);
    return out;
  }

  // Voxel centres o + [0, n - 1]^3 (index space).
  bool may_reach(const Coord& o, int n) const {
    if (n == 1) return voxel_may_reach(o);
    const Eigen::Vector3d c =
        to_cam_ * (Eigen::Vector3d(o.x(), o.y(), o.z()).array() + 0.5 * (n - 1)).matrix() +
        cam_offset_;
    const Eigen::Vector3d h = half_extent_ * (n - 1);
    const double z0 = std::max(c.z() - h.z(), z_clip_), z1 = c.z() + h.z();
    if (z1 < z_lo_ || z0 > z_hi_ || z0 > z1) return false;
    // x / z over the box [x0, x1] x [z0, z1] (z0 > 0) is smallest at x0 and the far z when x0 >= 0.
    // Two divisions for both axes; their rounding is far inside the pixel margin.
    const double near_inv = 1.0 / z0, far_inv = 1.0 / z1;
    auto span = [&](double x0, double x1, double f, double centre, int size, int& first,
                    int& last) {
      const double lo = f * x0 * (x0 >= 0 ? far_inv : near_inv) + centre,
                   hi = f * x1 * (x1 >= 0 ? near_inv : far_inv) + centre;
      first = std::max(0, pixel_floor(std::max(lo, -2.0) + 0.5 - pixel_margin_));
      last = std::min(size - 1, pixel_floor(std::min(hi, size + 1.0) + 0.5 + pixel_margin_));
      return first <= last;
    };
    int u0, u1, v0, v1;
    if (!span(c.x() - h.x(), c.x() + h.x(), k_.fx, k_.cx, width_, u0, u1) ||
        !span(c.y() - h.y(), c.y() + h.y(), k_.fy, k_.cy, height_, v0, v1))
      return false;
    return depths_.any_within(u0, v0, u1, v1, static_cast<float>(z0 - truncation_),
                              static_cast<float>(z1 + truncation_));
  }

 private:
  // floor(x) for x >= -4 (pixel coordinates are clamped first).
  static int pixel_floor(double x) { return static_cast<int>(x + 4.0) - 4; }

  // The same for one voxel centre: its one pixel, or two when it projects within the margin of
  // a pixel boundary.
  bool voxel_may_reach(const Coord& o) const {
    const Eigen::Vector3d c = to_cam_ * Eigen::Vector3d(o.x(), o.y(), o.z()) + cam_offset_;
    if (c.z() < z_clip_ || c.z() > z_hi_) return false;
    const double inv_z = 1.0 / c.z();  // one division; its rounding is far inside the margin
    const double fu = std::clamp(k_.fx * c.x() * inv_z + k_.cx, -2.0, width_ + 1.0);
    const double fv = std::clamp(k_.fy * c.y() * inv_z + k_.cy, -2.0, height_ + 1.0);
    const int u0 = std::max(0, pixel_floor(fu + 0.5 - pixel_margin_)),
              u1 = std::min(width_ - 1, pixel_floor(fu + 0.5 + pixel_margin_));
    const int v0 = std::max(0, pixel_floor(fv + 0.5 - pixel_margin_)),
              v1 = std::min(height_ - 1, pixel_floor(fv + 0.5 + pixel_margin_));
    if (u0 > u1 || v0 > v1) return false;
    return depths_.pixels_within(u0, v0, u1, v1, static_cast<float>(c.z() - truncation_),
                                 static_cast<float>(c.z() + truncation_));
  }

  static constexpr double kDepthMargin = 1e-4;  // metres
  // Pixels: pass 1 projects in float, whose rounding grows with the pixel coordinates.
  double pixel_margin_ = 0;
  const DepthPyramid& depths_;
  Intrinsics k_;
  int width_, height_;
  Eigen::Matrix3d to_cam_;  // index -> camera frame: to_cam_ * ijk + cam_offset_
  Eigen::Vector3d cam_offset_, half_extent_;
  double truncation_ = 0, z_lo_ = 0, z_hi_ = 0, z_clip_ = 0;
  bool any_ = false;
};

struct BandCell {
  std::uint64_t key;    // cell_key of the leaf cell
  std::uint64_t boxes;  // BandLeaves::boxes
};

Coord octant(const Coord& o, int i, int h) {
  return o + Coord(i & 1 ? h : 0, i & 2 ? h : 0, i & 4 ? h : 0);
}

// Bits 2i and 2i + 1 set for each bit i of the 4-bit `boxes`: a column's voxels from its boxes.
inline unsigned two_bits_each(unsigned boxes) {
  return ((boxes & 1u) * 3u) | ((boxes & 2u) * 6u) | ((boxes & 4u) * 12u) | ((boxes & 8u) * 24u);
}

// The bit number in BandLeaves::boxes of the box of 2^3 voxels holding leaf-local voxel (x, y, z).
inline int box_index(int x, int y, int z) { return ((x >> 1) << 4) | ((y >> 1) << 2) | (z >> 1); }
inline std::uint64_t box_bit(const Coord& l) {
  return std::uint64_t{1} << box_index(l.x(), l.y(), l.z());
}

// Adds every leaf inside the node of n^3 voxels at o (n a power of two >= kLeafDim) that holds a
// voxel passing the test, refining node by node. A leaf the map holds is kept when one of its
// boxes of 4^3 voxels passes, and marked by those boxes (pass 1 tests their voxels anyway: testing
// the 2^3 boxes as well cost more than the voxels it spared). One it would have to allocate is
// marked by its passing 2^3 boxes, and kept only when a voxel of them passes too.
template <class Exists>
void collect_band_leaves(const BandTest& test, const Coord& o, int n, Exists& exists,
                         std::vector<BandCell>& out) {
  if (!test.may_reach(o, n)) return;
  if (n > kLeafDim) {
    for (int i = 0; i < 8; ++i) collect_band_leaves(test, octant(o, i, n / 2), n / 2, exists, out);
    return;
  }
  const std::uint64_t key = cell_key(Coord(o.x() / kLeafDim, o.y() / kLeafDim, o.z() / kLeafDim));
  const bool held = exists(o);
  std::uint64_t boxes = 0;
  for (int i = 0; i < 8; ++i) {
    const Coord o4 = octant(o, i, 4);
    if (!test.may_reach(o4, 4)) continue;
    for (int j = 0; j < 8; ++j) {
      const Coord o2 = octant(o4, j, 2);
      if (held || test.may_reach(o2, 2)) boxes |= box_bit(o2 - o);
    }
  }
  if (!boxes) return;
  if (held) {
    out.push_back({key, boxes});
    return;
  }
  for (std::uint64_t rest = boxes; rest; rest &= rest - 1) {
    const int b = __builtin_ctzll(rest);
    const Coord o2 = o + Coord((b >> 4) << 1, ((b >> 2) & 3) << 1, (b & 3) << 1);
    for (int i = 0; i < 8; ++i)
      if (test.may_reach(octant(o2, i, 1), 1)) {
        out.push_back({key, boxes});
        return;
      }
  }
}

int floor_to(double x, int n) { return static_cast<int>(std::floor(x / n)) * n; }

}  // namespace

struct BandScratch::Levels {
  std::vector<PyramidLevel> levels;
};
BandScratch::BandScratch() = default;
BandScratch::~BandScratch() = default;
BandScratch::BandScratch(BandScratch&&) noexcept = default;
BandScratch& BandScratch::operator=(BandScratch&&) noexcept = default;

BandLeaves find_band(const DepthFrame& frame, const MapGrids& grids,
                     const IntegrationOptions& options, BandScratch* scratch) {
  const double vs = grids.settings.voxel_size;
  const double trunc = grids.settings.truncation;
  const Camera cam(frame.camera_to_world);
  const Intrinsics& k = frame.k;
  const Eigen::Vector3d origin_q = cam.t / vs;
  tbb::enumerable_thread_specific<std::vector<BandCell>> band_cells;
  tbb::enumerable_thread_specific<CellCollector> collectors;  // carving

  // The band: octree descent over the frustum's bounding box, from nodes of a few metres down to
  // leaves, their boxes of 2^3 voxels and single voxels, dropping every node BandTest rules out.
  // Work per frame follows the band's area, not the pixel count; each leaf is visited once.
  std::vector<PyramidLevel> own_levels;
  if (scratch && !scratch->levels_) scratch->levels_ = std::make_unique<BandScratch::Levels>();
  const DepthPyramid depths(frame.depth, scratch ? scratch->levels_->levels : own_levels);
  const BandTest test(frame, vs, trunc, depths);
  if (test.any()) {
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()),
                    hi = -lo;
    for (const Eigen::Vector3d& c : test.frustum_corners()) {
      const Eigen::Vector3d q = origin_q + cam.R * c / vs;
      lo = lo.cwiseMin(q), hi = hi.cwiseMax(q);
    }
    lo.array() -= 1, hi.array() += 1;
    int n = kLeafDim;
    while ((hi - lo).maxCoeff() > 8.0 * n) n *= 2;
    std::vector<Coord> nodes;
    for (int x = floor_to(lo.x(), n); x <= hi.x(); x += n)
      for (int y = floor_to(lo.y(), n); y <= hi.y(); y += n)
        for (int z = floor_to(lo.z(), n); z <= hi.z(); z += n) nodes.emplace_back(x, y, z);
    // Refine serially until there is enough work to share.
    while (n > kLeafDim && nodes.size() < 64) {
      std::vector<Coord> children;
      const int h = n / 2;
      for (const Coord& o : nodes)
        if (test.may_reach(o, n))
          for (int i = 0; i < 8; ++i) children.push_back(octant(o, i, h));
      nodes.swap(children);
      n = h;
    }
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nodes.size(), 1), [&](const auto& range) {
      std::vector<BandCell>& out = band_cells.local();
      auto accessor = grids.tsdf->getConstAccessor();
      auto exists = [&accessor](const Coord& leaf) { return accessor.probeConstLeaf(leaf); };
      for (std::size_t i = range.begin(); i != range.end(); ++i)
        collect_band_leaves(test, nodes[i], n, exists, out);
    });
  }

  if (options.carve) {
    // The allocated leaves between the camera and the band, along rays from every carve_stride-th
    // pixel of each 8 x 8 block.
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
        const int u1 = std::min(u0 + kBlock, frame.depth.cols),
                  v1 = std::min(v0 + kBlock, frame.depth.rows);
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
    });
  }

  std::vector<BandCell> cells;
  for (auto& part : band_cells) cells.insert(cells.end(), part.begin(), part.end());
  std::sort(cells.begin(), cells.end(),
            [](const BandCell& a, const BandCell& b) { return a.key < b.key; });
  if (options.carve) {
    // Carved leaves: every voxel may change.
    std::vector<CellCollector*> parts;
    for (auto& c : collectors) parts.push_back(&c);
    tbb::parallel_for(std::size_t{0}, parts.size(),
                      [&](std::size_t i) { parts[i]->sort_unique(); });
    std::vector<std::uint64_t> keys;
    for (auto* p : parts) {
      const auto middle = keys.insert(keys.end(), p->keys.begin(), p->keys.end());
      std::inplace_merge(keys.begin(), middle, keys.end());
    }
    keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
    std::vector<BandCell> merged;
    merged.reserve(cells.size() + keys.size());
    auto c = cells.begin();
    for (const std::uint64_t key : keys) {
      for (; c != cells.end() && c->key < key; ++c) merged.push_back(*c);
      if (c != cells.end() && c->key == key) ++c;
      merged.push_back({key, ~std::uint64_t{0}});
    }
    merged.insert(merged.end(), c, cells.end());
    cells.swap(merged);
  }
  BandLeaves band;
  band.origins.reserve(cells.size());
  band.boxes.reserve(cells.size());
  for (const BandCell& c : cells) {
    band.origins.push_back(origin_of_cell(cell_of_key(c.key)));
    band.boxes.push_back(c.boxes);
  }
  return band;
}

std::vector<Coord> band_leaf_origins(const DepthFrame& frame, const MapGrids& grids,
                                     const IntegrationOptions& options) {
  return find_band(frame, grids, options).origins;
}

IntegrationResult integrate_depth(MapGrids& grids, const std::vector<LeafSet>& leaves,
                                  const DepthFrame& frame, const IntegrationOptions& options,
                                  const LabelPass* labels, const std::vector<std::uint64_t>* boxes,
                                  SegmentBuffer recycled) {
  const float trunc = static_cast<float>(grids.settings.truncation);
  const float band = options.label_band > 0 ? options.label_band : trunc;
  const double vs = grids.settings.voxel_size;
  const bool with_color = grids.color && !frame.color.empty();
  const int width = frame.depth.cols, height = frame.depth.rows;
  const float max_weight = options.max_weight;
  const VoxelProjection projection(frame.camera_to_world, vs, frame.k);
  const float u_end = width - 0.5f, v_end = height - 0.5f;

  IntegrationResult result;
  std::optional<LabelTallies> tallies;
  if (labels) {
    // Every entry is written below, by the thread that owns its leaf.
    result.voxel_segment = std::move(recycled);
    result.voxel_segment.resize(leaves.size() * kLeafVoxels);
    result.labelled.resize(leaves.size() * kMaskWords);
    tallies.emplace(*labels);
  }
  std::atomic<std::size_t> newly_observed{0};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const auto& range) {
    LabelTallies::Tally* tally = labels ? &tallies->local() : nullptr;
    std::size_t activated = 0;
    for (std::size_t li = range.begin(); li != range.end(); ++li) {
      const LeafSet& leaf = leaves[li];
      std::int32_t* segments = nullptr;
      std::uint64_t* labelled = nullptr;
      if (labels) {
        segments = result.voxel_segment.data() + li * kLeafVoxels;
        labelled = result.labelled.data() + li * kMaskWords;
        std::fill_n(segments, kLeafVoxels, -1);
        std::fill_n(labelled, kMaskWords, 0);
      }
      const Coord o = leaf.tsdf->origin();
      const Eigen::Vector3d base = projection.leaf_base(o.x(), o.y(), o.z());
      float* tsdf = leaf.tsdf->buffer().data();
      float* weight = leaf.weight->buffer().data();
      const std::uint64_t marked = boxes && !options.carve ? (*boxes)[li] : ~std::uint64_t{0};
      // Set once per leaf from the voxels updated (all grids share the topology).
      std::uint64_t updated_words[kMaskWords] = {};
      for (int x = 0; x < kLeafDim; ++x) {
        for (int y = 0; y < kLeafDim; ++y) {
          // The marked boxes of this column, one bit per two voxels along z.
          const unsigned column = (marked >> box_index(x, y, 0)) & 0xF;
          if (!column) continue;
          // Phase 1: each voxel's pixel and sdf, and whether it takes the observation, with no
          // early exit between voxels: float projections (VoxelProjection, the same arithmetic
          // with or without a mask) with tests combined by & rather than && (no branches: 6 % of
          // this stage), then the depth lookups.
          int pixel_u[kLeafDim], pixel_v[kLeafDim];
          float sdfs[kLeafDim], pz[kLeafDim];
          int inside[kLeafDim];  // 0 or 1, int-sized as the lanes it is computed in
          const VoxelProjection::Column column_at = projection.column(base, x, y);
          for (int z = 0; z < kLeafDim; ++z) {
            float fu, fv;
            pz[z] = column_at.project(z, fu, fv);
            inside[z] =
                (pz[z] > 1e-6f) & (fu >= -0.5f) & (fu < u_end) & (fv >= -0.5f) & (fv < v_end);
            // Selected before the conversion, which is then always defined: no branch, and the
            // loop vectorises (with -fno-trapping-math, engine/CMakeLists.txt).
            pixel_u[z] = static_cast<int>((inside[z] ? fu : 0.0f) + 0.5f);
            pixel_v[z] = static_cast<int>((inside[z] ? fv : 0.0f) + 0.5f);
          }
          unsigned takes = 0;
          for (int z = 0; z < kLeafDim; ++z) {
            const float depth = frame.depth.ptr<float>(pixel_v[z])[pixel_u[z]];
            const float sdf = depth - pz[z];
            const bool in_band = sdf >= -trunc && (options.carve || sdf <= trunc);
            takes |= unsigned(inside[z] & (depth > 0) & in_band) << z;
            sdfs[z] = sdf;
          }
          takes &= two_bits_each(column);
          // Phase 2: the updates.
          for (; takes; takes &= takes - 1) {
            const int z = __builtin_ctz(takes);
            const int u = pixel_u[z], v = pixel_v[z];
            const float sdf = sdfs[z];
            const int n = (x << 6) | (y << 3) | z;
            updated_words[n >> 6] |= std::uint64_t{1} << (n & 63);
            const float obs = std::min(sdf, trunc);
            const float w_old = weight[n];
            const float w_new = w_old + 1.0f;
            tsdf[n] = (tsdf[n] * w_old + obs) / w_new;
            weight[n] = std::min(w_new, max_weight);
            if (with_color) {
              const cv::Vec3b c = frame.color.at<cv::Vec3b>(v, u);
              openvdb::Vec3s& col = leaf.color->buffer().data()[n];
              col = (col * w_old + openvdb::Vec3s(c[0], c[1], c[2])) / w_new;
            }
            if (!labels || std::abs(sdf) >= band) continue;
            const int segment = labels->segment_index->at<int>(v, u);
            segments[n] = segment;
            if (segment >= 0) labelled[n >> 6] |= std::uint64_t{1} << (n & 63);
            tallies->record(*tally, o.x() + x, o.y() + y, o.z() + z,
                            leaf.instance->buffer().data()[n],
                            leaf.instance_weight->buffer().data()[n], segment);
          }
        }
      }
      activated += mark_observed(leaf, updated_words, with_color);
    }
    newly_observed += activated;
  });
  result.newly_observed = newly_observed;

  if (labels) result.contingency = tallies->merge(vs);
  return result;
}

namespace {

// Per-thread changes of voxel counts by id: a flat array over the ids (the table's ids are dense
// from 1), with a map for ids outside it (negative or implausibly large ids from a foreign map).
// The same for the leaf origins where an id gained voxels.
struct CountChanges {
  static constexpr std::int32_t kFlatIds = 1 << 22;
  std::vector<std::int64_t> flat;
  std::map<std::int32_t, std::int64_t> other;
  std::vector<openvdb::CoordBBox> gained_flat;
  std::map<std::int32_t, openvdb::CoordBBox> gained_other;
  void add(std::int32_t id, std::int64_t delta) {
    if (id < 0 || id >= kFlatIds) {
      other[id] += delta;
      return;
    }
    if (static_cast<std::size_t>(id) >= flat.size()) flat.resize(std::size_t(id) * 2 + 16, 0);
    flat[id] += delta;
  }
  void gain(std::int32_t id, const openvdb::Coord& origin) {
    if (id < 0 || id >= kFlatIds) {
      gained_other[id].expand(origin);
      return;
    }
    if (static_cast<std::size_t>(id) >= gained_flat.size())
      gained_flat.resize(std::size_t(id) * 2 + 16);
    gained_flat[id].expand(origin);
  }
};

}  // namespace

VoteChanges vote_instances(const std::vector<LeafSet>& leaves, const SegmentBuffer& voxel_segment,
                           const LabelledMasks& labelled,
                           const std::vector<std::int32_t>& instance_of_segment,
                           VoteWeight weighting, VoteRule rule) {
  tbb::enumerable_thread_specific<CountChanges> changes;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const auto& range) {
    CountChanges& local = changes.local();
    for (std::size_t li = range.begin(); li != range.end(); ++li) {
      std::int32_t* ids = leaves[li].instance->buffer().data();
      float* weights = leaves[li].instance_weight->buffer().data();
      const float* tsdf_weights = leaves[li].weight->buffer().data();
      const std::int32_t* segments = voxel_segment.data() + li * kLeafVoxels;
      const std::uint64_t* words = labelled.data() + li * kMaskWords;
      for (int word = 0; word < kMaskWords; ++word)
        for (std::uint64_t bits = words[word]; bits; bits &= bits - 1) {
          const int n = word * 64 + __builtin_ctzll(bits);
          if (segments[n] < 0) continue;  // unlabelled since (outliers)
          const std::int32_t observed = instance_of_segment[segments[n]];
          if (observed == 0) continue;
          const std::int32_t before = ids[n];
          const float w = weighting == VoteWeight::kOne ? 1.0f : tsdf_weights[n];
          vote_once(ids[n], weights[n], observed, w, rule);
          if (ids[n] != before) {
            local.add(before, -1);
            local.add(ids[n], 1);
            local.gain(ids[n], leaves[li].instance->origin());
          }
        }
    }
  });
  // Integer sums: independent of the split.
  std::vector<std::int64_t> flat;
  std::map<std::int32_t, std::int64_t> other;
  for (const CountChanges& c : changes) {
    if (c.flat.size() > flat.size()) flat.resize(c.flat.size(), 0);
    for (std::size_t id = 0; id < c.flat.size(); ++id) flat[id] += c.flat[id];
    for (const auto& [id, delta] : c.other) other[id] += delta;
  }
  for (std::size_t id = 0; id < flat.size(); ++id)
    if (flat[id] != 0) other[static_cast<std::int32_t>(id)] += flat[id];
  VoteChanges out;
  for (const auto& [id, delta] : other)
    if (delta != 0 && id != 0) out.counts.emplace_back(id, delta);
  // Box unions: independent of the split too.
  std::vector<openvdb::CoordBBox> gained;
  std::map<std::int32_t, openvdb::CoordBBox> gained_other;
  for (const CountChanges& c : changes) {
    if (c.gained_flat.size() > gained.size()) gained.resize(c.gained_flat.size());
    for (std::size_t id = 0; id < c.gained_flat.size(); ++id) gained[id].expand(c.gained_flat[id]);
    for (const auto& [id, box] : c.gained_other) gained_other[id].expand(box);
  }
  for (std::size_t id = 0; id < gained.size(); ++id)
    if (!gained[id].empty()) gained_other[static_cast<std::int32_t>(id)].expand(gained[id]);
  for (const auto& [id, box] : gained_other)
    if (id != 0) out.gained.emplace_back(id, box);
  return out;
}

namespace {
// relabel_instances on one leaf; returns the voxels it relabelled.
std::int64_t relabel_leaf(openvdb::Int32Tree::LeafNodeType& leaf,
                          const std::vector<std::int32_t>& into) {
  const auto size = static_cast<std::int32_t>(into.size());
  std::int64_t relabelled = 0;
  std::int32_t* ids = leaf.buffer().data();
  for (int n = 0; n < kLeafVoxels; ++n)
    if (ids[n] > 0 && ids[n] < size && into[ids[n]] != 0) {
      ids[n] = into[ids[n]];
      ++relabelled;
    }
  return relabelled;
}

// Every leaf of `tree` (const leaves for a const tree).
template <typename Tree>
auto all_leaves(Tree& tree) {
  std::vector<decltype(tree.probeLeaf(openvdb::Coord()))> leaves;
  for (auto it = tree.beginLeaf(); it; ++it) leaves.push_back(&*it);
  return leaves;
}

// The leaves of `tree` whose origins lie in `origins`, probed cell by cell, or every leaf when the
// box spans so many cells that one pass over all of them is cheaper than probing.
template <typename Tree>
auto leaves_in_box(Tree& tree, const openvdb::CoordBBox& origins) {
  constexpr std::int64_t kMaxProbes = 1 << 16;
  // Each side at most kMaxProbes cells first, so that the product cannot overflow.
  std::int64_t cells = 1;
  for (int axis = 0; axis < 3 && cells <= kMaxProbes; ++axis)
    cells *= (std::int64_t(origins.max()[axis]) - origins.min()[axis]) / kLeafDim + 1;
  if (cells > kMaxProbes) return all_leaves(tree);
  std::vector<decltype(tree.probeLeaf(openvdb::Coord()))> held;
  for (int x = origins.min().x(); x <= origins.max().x(); x += kLeafDim)
    for (int y = origins.min().y(); y <= origins.max().y(); y += kLeafDim)
      for (int z = origins.min().z(); z <= origins.max().z(); z += kLeafDim)
        if (auto* leaf = tree.probeLeaf(openvdb::Coord(x, y, z))) held.push_back(leaf);
  return held;
}

// Calls f(id) for the id at each of the 6 face neighbours of voxel c.
template <typename F>
void for_each_face_neighbour(openvdb::tree::ValueAccessor<const openvdb::Int32Tree>& accessor,
                             const openvdb::Coord& c, F&& f) {
  for (int axis = 0; axis < 3; ++axis)
    for (int step : {-1, 1}) {
      openvdb::Coord q = c;
      q[axis] += step;
      f(accessor.getValue(q));
    }
}
}  // namespace

std::int64_t relabel_instances(MapGrids& grids, const std::vector<std::int32_t>& into) {
  openvdb::tree::LeafManager<openvdb::Int32Tree> leaves(grids.instance->tree());
  std::atomic<std::int64_t> relabelled{0};
  leaves.foreach ([&](openvdb::Int32Tree::LeafNodeType& leaf, std::size_t) {
    relabelled += relabel_leaf(leaf, into);
  });
  return relabelled;
}

std::int64_t relabel_instance(MapGrids& grids, std::int32_t from, std::int32_t into,
                              const openvdb::CoordBBox& origins) {
  if (origins.empty()) return 0;
  std::vector<std::int32_t> table(static_cast<std::size_t>(from) + 1, 0);
  table[from] = into;
  const auto held = leaves_in_box(grids.instance->tree(), origins);
  std::atomic<std::int64_t> relabelled{0};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, held.size()), [&](const auto& range) {
    std::int64_t here = 0;
    for (std::size_t i = range.begin(); i != range.end(); ++i)
      here += relabel_leaf(*held[i], table);
    relabelled += here;
  });
  return relabelled;
}

namespace {

// Over `leaves` of `tree`, in parallel: for every voxel whose id `selected(id)` accepts,
// add(tally, id, other) for each of its face neighbours' ids. One Tally per task (integer sums,
// so the caller's combination is the same for any split).
template <typename Tally, typename Selected, typename Add>
tbb::enumerable_thread_specific<Tally> tally_face_contacts(
    const openvdb::Int32Tree& tree,
    const std::vector<const openvdb::Int32Tree::LeafNodeType*>& leaves, Selected&& selected,
    Add&& add) {
  tbb::enumerable_thread_specific<Tally> local;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()), [&](const auto& range) {
    Tally& tally = local.local();
    openvdb::tree::ValueAccessor<const openvdb::Int32Tree> accessor(tree);
    for (std::size_t li = range.begin(); li != range.end(); ++li) {
      const auto& leaf = *leaves[li];
      const std::int32_t* ids = leaf.buffer().data();
      for (int n = 0; n < kLeafVoxels; ++n) {
        if (!selected(ids[n])) continue;
        for_each_face_neighbour(accessor, leaf.offsetToGlobalCoord(n),
                                [&](std::int32_t other) { add(tally, ids[n], other); });
      }
    }
  });
  return local;
}

}  // namespace

std::map<std::pair<std::int32_t, std::int32_t>, std::int64_t> instance_contacts(
    const MapGrids& grids, const std::vector<char>& of) {
  using Contacts = std::map<std::pair<std::int32_t, std::int32_t>, std::int64_t>;
  const auto flagged = [&of](std::int32_t id) {
    return id > 0 && static_cast<std::size_t>(id) < of.size() && of[id];
  };
  const openvdb::Int32Tree& tree = grids.instance->tree();
  const auto local = tally_face_contacts<Contacts>(
      tree, all_leaves(tree), flagged, [](Contacts& contacts, std::int32_t id, std::int32_t other) {
        if (other > 0 && other != id) ++contacts[{id, other}];
      });
  Contacts all;  // integer sums: independent of the split
  for (const Contacts& c : local)
    for (const auto& [pair, count] : c) all[pair] += count;
  return all;
}

InstanceContact instance_contact(const MapGrids& grids, std::int32_t of, std::int32_t with,
                                 const openvdb::CoordBBox& origins) {
  InstanceContact total;
  if (origins.empty() || of <= 0) return total;
  const openvdb::Int32Tree& tree = grids.instance->tree();
  const auto local = tally_face_contacts<InstanceContact>(
      tree, leaves_in_box(tree, origins), [of](std::int32_t id) { return id == of; },
      [of, with](InstanceContact& counts, std::int32_t, std::int32_t other) {
        if (other <= 0 || other == of) return;
        ++counts.with_any;
        if (other == with) ++counts.with;
      });
  for (const InstanceContact& c : local) {
    total.with += c.with;
    total.with_any += c.with_any;
  }
  return total;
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

std::vector<openvdb::CoordBBox> instance_extents(const MapGrids& grids) {
  std::vector<openvdb::CoordBBox> extents(1);
  for (auto it = grids.instance->tree().cbeginValueOn(); it; ++it) {
    const std::int32_t id = *it;
    if (id <= 0) continue;
    if (static_cast<std::size_t>(id) >= extents.size()) extents.resize(id + 1);
    extents[id].expand(it.getBoundingBox() & ~(kLeafDim - 1));  // voxels -> leaf origins
  }
  return extents;
}

}  // namespace pvdb
