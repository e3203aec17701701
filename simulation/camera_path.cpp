#include "simulation/camera_path.h"

#include <algorithm>
#include <cmath>
#include <queue>

#include "io/error.h"
#include "simulation/random.h"

namespace pvdb::sim {

namespace {

constexpr double kCell = 0.1;  // metres per occupancy cell

// 2D occupancy of the camera's height band: which cells the camera centre may occupy.
struct FreeSpace {
  Eigen::Vector2d origin;
  int nx = 0, ny = 0;
  std::vector<std::uint8_t> free;
  std::vector<float> distance;  // approximate distance to the nearest occupied cell (cost only)

  int index(int i, int j) const { return j * nx + i; }
  Eigen::Vector2d centre(int i, int j) const {
    return origin + kCell * Eigen::Vector2d(i + 0.5, j + 0.5);
  }
  bool cell_of(const Eigen::Vector2d& p, int& i, int& j) const {
    i = static_cast<int>(std::floor((p.x() - origin.x()) / kCell));
    j = static_cast<int>(std::floor((p.y() - origin.y()) / kCell));
    return i >= 0 && j >= 0 && i < nx && j < ny;
  }
  bool is_free(const Eigen::Vector2d& p) const {
    int i, j;
    return cell_of(p, i, j) && free[index(i, j)];
  }
};

FreeSpace build_free_space(const Scene& scene, const CameraPathOptions& o) {
  FreeSpace fs;
  Eigen::AlignedBox2d bounds;
  for (const auto& v : scene.vertices) bounds.extend(Eigen::Vector2d(v.x(), v.y()));
  fs.origin = bounds.min() - Eigen::Vector2d(0.5, 0.5);
  fs.nx = static_cast<int>(std::ceil(bounds.sizes().x() / kCell)) + 10;
  fs.ny = static_cast<int>(std::ceil(bounds.sizes().y() / kCell)) + 10;
  const std::size_t n = static_cast<std::size_t>(fs.nx) * fs.ny;
  std::vector<std::uint8_t> floor(n, 0), occupied(n, 0);
  const double band_lo = scene.floor_z + o.min_height - o.clearance;
  const double band_hi = scene.floor_z + o.max_height + o.headroom;
  for (const auto& v : scene.vertices) {
    int i, j;
    if (!fs.cell_of(Eigen::Vector2d(v.x(), v.y()), i, j)) continue;
    if (v.z() < scene.floor_z + 0.08) floor[fs.index(i, j)] = 1;
    if (v.z() >= band_lo && v.z() <= band_hi) occupied[fs.index(i, j)] = 1;
  }
  // Walkable: floor under the cell, or a small hole in a scanned floor (most neighbours floor).
  std::vector<std::uint8_t> walkable(n, 0);
  for (int j = 1; j + 1 < fs.ny; ++j) {
    for (int i = 1; i + 1 < fs.nx; ++i) {
      int count = 0;
      for (int dj = -1; dj <= 1; ++dj) {
        for (int di = -1; di <= 1; ++di) count += floor[fs.index(i + di, j + dj)];
      }
      walkable[fs.index(i, j)] = floor[fs.index(i, j)] || count >= 6;
    }
  }
  // Blocked: within clearance of an occupied cell (cell centres), or next to non-walkable cells.
  fs.free.assign(n, 0);
  for (std::size_t k = 0; k < n; ++k) fs.free[k] = walkable[k];
  const int r = static_cast<int>(std::ceil(o.clearance / kCell));
  for (int j = 0; j < fs.ny; ++j) {
    for (int i = 0; i < fs.nx; ++i) {
      const bool occ = occupied[fs.index(i, j)];
      if (!occ && walkable[fs.index(i, j)]) continue;
      const int rr = occ ? r : 2;
      for (int dj = -rr; dj <= rr; ++dj) {
        for (int di = -rr; di <= rr; ++di) {
          const int a = i + di, b = j + dj;
          if (a < 0 || b < 0 || a >= fs.nx || b >= fs.ny) continue;
          if (kCell * std::hypot(di, dj) < (occ ? o.clearance : 0.2)) fs.free[fs.index(a, b)] = 0;
        }
      }
    }
  }
  // Chamfer distance to non-free cells, for a path cost that prefers open space.
  fs.distance.assign(n, 1e6f);
  for (std::size_t k = 0; k < n; ++k) {
    if (!fs.free[k]) fs.distance[k] = 0;
  }
  const float diag = static_cast<float>(std::sqrt(2.0) * kCell),
              straight = static_cast<float>(kCell);
  for (int pass = 0; pass < 2; ++pass) {
    for (int jj = 0; jj < fs.ny; ++jj) {
      for (int ii = 0; ii < fs.nx; ++ii) {
        const int i = pass ? fs.nx - 1 - ii : ii, j = pass ? fs.ny - 1 - jj : jj, s = pass ? 1 : -1;
        float& d = fs.distance[fs.index(i, j)];
        const int nb[4][2] = {{s, 0}, {0, s}, {s, s}, {-s, s}};
        for (const auto& q : nb) {
          const int a = i + q[0], b = j + q[1];
          if (a < 0 || b < 0 || a >= fs.nx || b >= fs.ny) continue;
          d = std::min(d, fs.distance[fs.index(a, b)] + (q[0] && q[1] ? diag : straight));
        }
      }
    }
  }
  return fs;
}

// The free cell nearest to p (breadth-first over the grid), or false when none within 3 m.
bool snap(const FreeSpace& fs, const Eigen::Vector2d& p, int& out) {
  int i, j;
  if (!fs.cell_of(p, i, j)) return false;
  const int r_max = static_cast<int>(3.0 / kCell);
  for (int r = 0; r <= r_max; ++r) {
    double best = 1e18;
    out = -1;
    for (int dj = -r; dj <= r; ++dj) {
      for (int di = -r; di <= r; ++di) {
        if (std::max(std::abs(di), std::abs(dj)) != r) continue;
        const int a = i + di, b = j + dj;
        if (a < 0 || b < 0 || a >= fs.nx || b >= fs.ny || !fs.free[fs.index(a, b)]) continue;
        const double d = (fs.centre(a, b) - p).squaredNorm();
        if (d < best) best = d, out = fs.index(a, b);
      }
    }
    if (out >= 0) return true;
  }
  return false;
}

// A* over free cells, 8-connected; cost = length * (1 + 2 (1 - d/1m)+) favours open space.
std::vector<int> astar(const FreeSpace& fs, int from, int to) {
  const std::size_t n = fs.free.size();
  std::vector<double> g(n, 1e18);
  std::vector<int> parent(n, -1);
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> open;
  const Eigen::Vector2d goal = fs.centre(to % fs.nx, to / fs.nx);
  g[from] = 0;
  open.push({0, from});
  while (!open.empty()) {
    const auto [f, k] = open.top();
    open.pop();
    if (k == to) break;
    const int i = k % fs.nx, j = k / fs.nx;
    if (f - (fs.centre(i, j) - goal).norm() > g[k] + 1e-9) continue;  // stale entry
    for (int dj = -1; dj <= 1; ++dj) {
      for (int di = -1; di <= 1; ++di) {
        if (!di && !dj) continue;
        const int a = i + di, b = j + dj;
        if (a < 0 || b < 0 || a >= fs.nx || b >= fs.ny) continue;
        const int q = fs.index(a, b);
        if (!fs.free[q]) continue;
        if (di && dj && (!fs.free[fs.index(i + di, j)] || !fs.free[fs.index(i, j + dj)])) continue;
        const double penalty = 1 + 2 * std::max(0.0, 1.0 - fs.distance[q]);
        const double cost = g[k] + kCell * std::hypot(di, dj) * penalty;
        if (cost < g[q]) {
          g[q] = cost;
          parent[q] = k;
          open.push({cost + (fs.centre(a, b) - goal).norm(), q});
        }
      }
    }
  }
  std::vector<int> path;
  if (g[to] >= 1e18) return path;
  for (int k = to; k != -1; k = parent[k]) path.push_back(k);
  std::reverse(path.begin(), path.end());
  return path;
}

// Resamples a polyline at a fixed spacing.
std::vector<Eigen::Vector2d> resample(const std::vector<Eigen::Vector2d>& line, double step) {
  std::vector<Eigen::Vector2d> out{line.front()};
  double carry = 0;
  for (std::size_t k = 1; k < line.size(); ++k) {
    const Eigen::Vector2d a = line[k - 1], b = line[k];
    const double len = (b - a).norm();
    double t = step - carry;
    while (t <= len) {
      out.push_back(a + (b - a) * (t / len));
      t += step;
    }
    carry = len - (t - step);
  }
  return out;
}

// Moving average over +-half samples; a smoothed point that leaves free space keeps its old value.
void smooth(std::vector<Eigen::Vector2d>& p, int half, const FreeSpace& fs) {
  const std::vector<Eigen::Vector2d> in = p;
  const int n = static_cast<int>(in.size());
  for (int k = 0; k < n; ++k) {
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    int count = 0;
    for (int d = -half; d <= half; ++d) {
      const int q = std::clamp(k + d, 0, n - 1);
      sum += in[q];
      ++count;
    }
    const Eigen::Vector2d avg = sum / count;
    if (fs.is_free(avg)) p[k] = avg;
  }
}

}  // namespace

std::vector<Eigen::Matrix4d> generate_camera_path(const Scene& scene, const CameraPathOptions& o) {
  if (scene.vertices.empty()) throw InputError(scene.name, "the scene is empty");
  const FreeSpace fs = build_free_space(scene, o);
  Rng rng(stream_seed(o.seed, 2));

  std::vector<Eigen::AlignedBox2d> rooms = scene.rooms;
  if (rooms.empty()) {
    Eigen::AlignedBox2d all;
    for (int j = 0; j < fs.ny; ++j) {
      for (int i = 0; i < fs.nx; ++i) {
        if (fs.free[fs.index(i, j)]) all.extend(fs.centre(i, j));
      }
    }
    if (all.isEmpty()) throw InputError(scene.name, "no free space for the camera");
    rooms.push_back(all);
  }
  // Waypoints: a counter-clockwise loop inside each room, starting nearest the previous point.
  std::vector<int> waypoints;
  const double phase = rng.uniform(0, 2 * M_PI);
  for (const auto& room : rooms) {
    const Eigen::Vector2d c = room.center();
    const double a = std::max(0.15, room.sizes().x() / 2 - 1.3);
    const double b = std::max(0.15, room.sizes().y() / 2 - 1.3);
    const int count =
        std::max(6, static_cast<int>(std::ceil(2 * M_PI * std::sqrt((a * a + b * b) / 2) / 0.8)));
    std::vector<Eigen::Vector2d> loop;
    for (int k = 0; k < count; ++k) {
      const double t = phase + 2 * M_PI * k / count;
      loop.push_back(c + Eigen::Vector2d(a * std::cos(t), b * std::sin(t)));
    }
    std::size_t start = 0;
    if (!waypoints.empty()) {
      const Eigen::Vector2d last = fs.centre(waypoints.back() % fs.nx, waypoints.back() / fs.nx);
      for (std::size_t k = 1; k < loop.size(); ++k) {
        if ((loop[k] - last).norm() < (loop[start] - last).norm()) start = k;
      }
    }
    for (std::size_t k = 0; k <= loop.size(); ++k) {
      int cell;
      if (snap(fs, loop[(start + k) % loop.size()], cell) &&
          (waypoints.empty() || waypoints.back() != cell)) {
        waypoints.push_back(cell);
      }
    }
  }
  if (waypoints.empty()) throw InputError(scene.name, "no free space for the camera");
  // Join the waypoints with A* paths; unreachable waypoints are skipped.
  std::vector<int> cells{waypoints.front()};
  for (std::size_t k = 1; k < waypoints.size(); ++k) {
    const std::vector<int> leg = astar(fs, cells.back(), waypoints[k]);
    if (leg.empty()) continue;
    cells.insert(cells.end(), leg.begin() + 1, leg.end());
  }
  std::vector<Eigen::Vector2d> line;
  for (int k : cells) line.push_back(fs.centre(k % fs.nx, k / fs.nx));
  if (line.size() < 2) line.push_back(line.front() + Eigen::Vector2d(0.01, 0));
  const double step = 0.02;
  std::vector<Eigen::Vector2d> dense = resample(line, step);
  for (int pass = 0; pass < 3; ++pass) smooth(dense, 15, fs);
  const int m = static_cast<int>(dense.size());

  // Heading along the path, unwrapped and smoothed over +-0.6 m.
  std::vector<double> heading(m), arc(m, 0.0);
  for (int k = 0; k < m; ++k) {
    const Eigen::Vector2d d = dense[std::min(m - 1, k + 10)] - dense[std::max(0, k - 10)];
    heading[k] = d.squaredNorm() > 1e-12 ? std::atan2(d.y(), d.x()) : (k ? heading[k - 1] : 0.0);
    if (k) {
      while (heading[k] - heading[k - 1] > M_PI) heading[k] -= 2 * M_PI;
      while (heading[k] - heading[k - 1] < -M_PI) heading[k] += 2 * M_PI;
      arc[k] = arc[k - 1] + (dense[k] - dense[k - 1]).norm();
    }
  }
  std::vector<double> yaw_base(m);
  for (int k = 0; k < m; ++k) {
    double sum = 0;
    int count = 0;
    for (int d = -30; d <= 30; ++d) sum += heading[std::clamp(k + d, 0, m - 1)], ++count;
    yaw_base[k] = sum / count;
  }

  // Frames at uniform arc length, with slow sweeps of yaw, pitch, roll and height.
  const double p_yaw = rng.uniform(0, 2 * M_PI), p_pitch = rng.uniform(0, 2 * M_PI);
  const double p_height = rng.uniform(0, 2 * M_PI), p_roll = rng.uniform(0, 2 * M_PI);
  const double total = arc.back();
  const double mid = (o.min_height + o.max_height) / 2, amp = (o.max_height - o.min_height) / 2;
  std::vector<Eigen::Matrix4d> poses;
  int k = 0;
  for (int f = 0; f < o.frames; ++f) {
    const double s = o.frames > 1 ? total * f / (o.frames - 1) : 0.0;
    while (k + 1 < m - 1 && arc[k + 1] < s) ++k;
    const int k1 = std::min(k + 1, m - 1);
    const double span = arc[k1] - arc[k];
    const double t = span > 0 ? std::clamp((s - arc[k]) / span, 0.0, 1.0) : 0.0;
    const Eigen::Vector2d xy = dense[k] + (dense[k1] - dense[k]) * t;
    const double base = yaw_base[k] + (yaw_base[k1] - yaw_base[k]) * t;
    // Loops run counter-clockwise: the sweep turns from the nearby walls (right) across the room
    // centre (left).
    const double yaw = base - 0.2 + 1.4 * std::sin(2 * M_PI * s / 3.1 + p_yaw);
    const double pitch = -0.35 + 0.26 * std::sin(2 * M_PI * s / 2.3 + p_pitch);
    const double roll = 0.05 * std::sin(2 * M_PI * s / 1.7 + p_roll);
    const double z = scene.floor_z + mid + amp * std::sin(2 * M_PI * s / 4.1 + p_height);
    const Eigen::Vector3d forward(std::cos(pitch) * std::cos(yaw), std::cos(pitch) * std::sin(yaw),
                                  std::sin(pitch));
    const Eigen::Vector3d right0 = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
    const Eigen::Vector3d down0 = forward.cross(right0);
    const Eigen::Vector3d right = std::cos(roll) * right0 + std::sin(roll) * down0;
    const Eigen::Vector3d down = forward.cross(right);
    Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
    pose.block<3, 1>(0, 0) = right;
    pose.block<3, 1>(0, 1) = down;
    pose.block<3, 1>(0, 2) = forward;
    pose.block<3, 1>(0, 3) = Eigen::Vector3d(xy.x(), xy.y(), z);
    poses.push_back(pose);
  }
  return poses;
}

}  // namespace pvdb::sim
