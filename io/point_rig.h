#pragma once
// The scans of a sensor rig: one or more point-cloud sequences (io/point_sequence.h) of one
// vehicle, merged into one stream of scans in time order, every scan posed in one world frame.
//  - World frame: a KITTI sequence's poses are camera-0 poses and its calib.txt's Tr is that
//    sensor's own sensor-to-camera-0 transform, so scan n of sensor s is at Tr_0^-1 * pose_n *
//    Tr_s: the world is the first sensor's frame at its first pose, shared by every sensor.
//    Point-cloud layouts (points/ + pose/) give sensor-to-world poses already and are taken as
//    they are. All sensors of a rig have one layout.
//  - Order: by the times in each sequence's times.txt (one time a line, seconds, as KITTI ships
//    it) when every sensor has one, ties in sensor order; else scan by scan, index 0 of each
//    sensor in sensor order, then index 1, and so on.
//  - A rig of one sensor is that sequence as it is, numbered by its own scan numbers. With two or
//    more, a scan's number is its position in the merged stream.
#include <Eigen/Core>
#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

#include "io/point_sequence.h"

namespace pvdb {

class PointRig {
 public:
  // Opens every directory (PointSequence::open with `options`; the first sensor's range limits
  // and categories hold for all). Throws InputError naming the directory or file for a sensor
  // that is not a point-cloud layout or is given twice, layouts that differ, sensors with and
  // without labels, or a times.txt that is malformed, has fewer lines than scans, or runs
  // backwards.
  static PointRig open(const std::vector<std::filesystem::path>& dirs,
                       const PointSequenceOptions& options = {});

  std::size_t sensors() const { return sensors_.size(); }
  const PointSequence& sensor(std::size_t s) const { return sensors_.at(s); }
  PointLayout layout() const { return sensors_.front().layout(); }
  double min_range() const { return sensors_.front().min_range(); }
  double max_range() const { return sensors_.front().max_range(); }
  bool has_labels() const { return sensors_.front().has_labels(); }
  bool timed() const { return timed_; }  // merged by times.txt, not scan by scan

  std::size_t size() const { return order_.size(); }
  int frame_number(std::size_t i) const;
  std::size_t sensor_of(std::size_t i) const { return order_.at(i).sensor; }
  std::size_t index_in_sensor(std::size_t i) const { return order_.at(i).index; }
  // Where the scan numbered `number` (frame_number) takes its pose from, for messages.
  std::string pose_source(int number) const;
  // The pose that takes sensor s's own world frame to the rig's (identity for s = 0).
  const Eigen::Matrix4d& sensor_world_to_rig(std::size_t s) const { return align_.at(s); }

  // Scan i of the merged stream, posed in the rig's world; number = frame_number(i). Safe to
  // call for several scans at once; throws as PointSequence::load.
  PointFrameData load(std::size_t i, bool with_labels) const;

 private:
  struct Entry {
    std::size_t sensor, index;
  };
  std::vector<PointSequence> sensors_;
  std::vector<Eigen::Matrix4d> align_;
  std::vector<Entry> order_;
  bool timed_ = false;
};

}  // namespace pvdb
