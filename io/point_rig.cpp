#include "io/point_rig.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <fstream>

#include "io/error.h"
#include "io/pose.h"

namespace pvdb {

namespace fs = std::filesystem;

namespace {

bool same_categories(const CategorySet& a, const CategorySet& b) {
  return std::equal(a.all().begin(), a.all().end(), b.all().begin(), b.all().end(),
                    [](const Category& x, const Category& y) {
                      return x.id == y.id && x.name == y.name && x.is_thing == y.is_thing;
                    });
}

// The time of every line of `dir`/times.txt (empty lines skipped), or none without the file.
std::vector<double> read_times(const fs::path& dir) {
  const fs::path file = dir / "times.txt";
  std::vector<double> times;
  std::ifstream in(file);
  if (!in) return times;
  std::string line, bad;
  for (int number = 1; std::getline(in, line); ++number) {
    const auto v = numbers_in(line, bad);
    if (!v)
      throw InputError(file.string(),
                       "line " + std::to_string(number) + ": not a time: '" + bad + "'");
    if (v->empty()) continue;
    const double t = v->front();
    if (v->size() != 1 || !std::isfinite(t))
      throw InputError(file.string(), "line " + std::to_string(number) +
                                          ": expected one finite time, found '" + line + "'");
    if (!times.empty() && t < times.back())
      throw InputError(file.string(), "line " + std::to_string(number) + ": runs backwards (" +
                                          std::to_string(t) + " after " +
                                          std::to_string(times.back()) + ")");
    times.push_back(t);
  }
  return times;
}

}  // namespace

PointRig PointRig::open(const std::vector<fs::path>& dirs, const PointSequenceOptions& options) {
  if (dirs.empty()) throw InputError("--sequence", "a rig needs at least one sensor");
  PointRig rig;
  std::vector<fs::path> seen;
  for (const fs::path& dir : dirs) {
    std::error_code ec;
    fs::path canonical = fs::weakly_canonical(dir, ec);
    if (ec) canonical = dir.lexically_normal();  // PointSequence::open below names the problem
    if (std::find(seen.begin(), seen.end(), canonical) != seen.end())
      throw InputError(dir.string(), "appears twice in the rig (each sensor once)");
    seen.push_back(canonical);
    if (fs::is_directory(dir) && !PointSequence::detect(dir))
      throw InputError(dir.string(),
                       "not a point-cloud layout (KITTI velodyne/ or points/ + "
                       "pose/): a rig's sensors are range sensors");
    rig.sensors_.push_back(PointSequence::open(dir, options));
    const PointSequence& s = rig.sensors_.back();
    const PointSequence& first = rig.sensors_.front();
    if (s.layout() != first.layout())
      throw InputError(dir.string(), std::string("is a ") + to_string(s.layout()) +
                                         " sequence; the rig's first sensor is " +
                                         to_string(first.layout()));
    if (s.has_labels() != first.has_labels())
      throw InputError(dir.string(), std::string(s.has_labels() ? "has" : "has no") +
                                         " per-point labels; the rig's first sensor " +
                                         (first.has_labels() ? "has" : "has none"));
    if (!same_categories(s.categories(), first.categories()))
      throw InputError(dir.string(), "its categories differ from the rig's first sensor's");
    // KITTI: Tr_0^-1 * pose * Tr_s = (Tr_0^-1 Tr_s) * (Tr_s^-1 * pose * Tr_s).
    rig.align_.push_back(first.velodyne_to_camera().inverse() * s.velodyne_to_camera());
  }
  if (dirs.size() == 1) {
    for (std::size_t i = 0; i < rig.sensors_[0].size(); ++i) rig.order_.push_back({0, i});
    return rig;
  }
  std::vector<std::vector<double>> times;
  rig.timed_ = true;
  for (const PointSequence& s : rig.sensors_) {
    times.push_back(read_times(s.root()));
    if (times.back().empty()) {
      rig.timed_ = false;
      continue;
    }
    const int last = s.frame_number(s.size() - 1);
    if (last >= static_cast<int>(times.back().size()))
      throw InputError((s.root() / "times.txt").string(),
                       "holds " + std::to_string(times.back().size()) + " times, but " +
                           s.scan_path(last).string() + " needs time " + std::to_string(last));
  }
  for (std::size_t s = 0; s < rig.sensors_.size(); ++s)
    for (std::size_t i = 0; i < rig.sensors_[s].size(); ++i) rig.order_.push_back({s, i});
  // Stable: ties keep sensor order, then scan order.
  auto key = [&](const Entry& e) {
    return rig.timed_ ? times[e.sensor][rig.sensors_[e.sensor].frame_number(e.index)]
                      : static_cast<double>(e.index);
  };
  std::stable_sort(rig.order_.begin(), rig.order_.end(), [&](const Entry& a, const Entry& b) {
    const double ka = key(a), kb = key(b);
    return ka < kb || (ka == kb && a.sensor < b.sensor);
  });
  return rig;
}

int PointRig::frame_number(std::size_t i) const {
  const Entry& e = order_.at(i);
  return sensors_.size() == 1 ? sensors_[0].frame_number(e.index) : static_cast<int>(i);
}

std::string PointRig::pose_source(int number) const {
  if (sensors_.size() == 1) return sensors_[0].pose_source(number);
  const Entry& e = order_.at(static_cast<std::size_t>(number));
  const PointSequence& s = sensors_[e.sensor];
  return s.pose_source(s.frame_number(e.index));
}

PointFrameData PointRig::load(std::size_t i, bool with_labels) const {
  const Entry& e = order_.at(i);
  PointFrameData f = sensors_[e.sensor].load(e.index, with_labels);
  f.number = frame_number(i);
  if (e.sensor != 0 && f.pose.status == PoseStatus::kValid)
    f.pose.camera_to_world = align_[e.sensor] * f.pose.camera_to_world;
  return f;
}

}  // namespace pvdb
