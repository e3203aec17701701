#include "apps/options.h"

#include <stdexcept>

namespace pvdb::apps {

void MapperCliOptions::add_to(CLI::App& cmd) {
  cmd.add_option("--voxel-size", base.voxel_size, "Voxel size in metres")->capture_default_str();
  cmd.add_option("--truncation", base.truncation, "Truncation distance in metres (default 3 voxels)");
  cmd.add_option("--depth-min", base.depth_min, "Nearest valid depth, metres")->capture_default_str();
  cmd.add_option("--depth-max", base.depth_max, "Farthest valid depth, metres")->capture_default_str();
  cmd.add_option("--max-weight", base.max_weight, "TSDF weight cap")->capture_default_str();
  cmd.add_option("--scale", base.scale, "Input resolution as a fraction of the depth image (0.1, 0.5, 1)")
      ->capture_default_str();
  cmd.add_option("--pixel-stride", pixel_stride, "Use every k-th pixel (same as --scale 1/k)");
  cmd.add_option("--label-band", base.label_band,
                 "Voxels within this |sdf| (metres) of the surface take labels (0 = truncation)");
  cmd.add_flag("--carve", base.carve, "Also update allocated voxels in front of the band (free space)");
  cmd.add_flag("--no-color", no_color, "Do not integrate colour");
  cmd.add_option("--association", association, "hungarian | greedy")->capture_default_str();
  cmd.add_option("--likelihood", likelihood, "iou | bhattacharyya")->capture_default_str();
  cmd.add_option("--threshold", threshold, "paper (1/n) | released (0.25/detections) | a value")
      ->capture_default_str();
  cmd.add_option("--threshold-multiplier", base.association.multiplier, "Scales the association threshold")
      ->capture_default_str();
  cmd.add_option("--min-likelihood", base.association.min_likelihood,
                 "Hungarian: raw IoU (likelihood) a match must reach; 0 = the paper's rule")
      ->capture_default_str();
  cmd.add_option("--greedy-iou", base.association.greedy_iou, "IoU a greedy match must exceed")
      ->capture_default_str();
  cmd.add_option("--outliers", outliers, "Drop outlier voxels of detections: none | dbscan | gaussian")
      ->capture_default_str();
  cmd.add_option("--dbscan-min-cluster", base.outliers.dbscan_min_cluster, "DBSCAN: smallest kept cluster (voxels)")
      ->capture_default_str();
  cmd.add_option("--gaussian-confidence", base.outliers.gaussian_confidence,
                 "Gaussian interval: kept probability mass")->capture_default_str();
  cmd.add_option("--min-segment-pixels", base.min_segment_pixels,
                 "Smaller segments (on the scaled image) are ignored")->capture_default_str();
  cmd.add_option("--class-threshold", base.class_threshold, "Eq. 2 theta: winning class share, else void")
      ->capture_default_str();
  cmd.add_flag("--released-vote", released_vote, "Eq. 1 flip sets W := w - W as in the released code");
}

MapperOptions MapperCliOptions::resolve() const {
  MapperOptions o = base;
  o.with_color = !no_color;
  if (pixel_stride < 0) throw std::invalid_argument("--pixel-stride must be positive");
  if (pixel_stride > 0) o.scale = 1.0 / pixel_stride;
  if (!(o.depth_min >= 0) || !(o.depth_max > o.depth_min))
    throw std::invalid_argument("--depth-min/--depth-max must satisfy 0 <= min < max");
  if (!(o.max_weight >= 1)) throw std::invalid_argument("--max-weight must be at least 1");
  if (!(o.class_threshold >= 0 && o.class_threshold < 1))
    throw std::invalid_argument("--class-threshold must be in [0, 1)");
  o.association.method = association::parse_method(association);
  o.association.likelihood = association::parse_likelihood(likelihood);
  const association::ThresholdChoice t = association::parse_threshold(threshold);
  o.association.rule = t.rule;
  o.association.value = t.value;
  o.released_vote = released_vote;
  o.outliers.filter = association::parse_outlier_filter(outliers);
  return o;
}

}  // namespace pvdb::apps
