#include "apps/options.h"

#include <cmath>
#include <stdexcept>

#include "apps/cli_checks.h"

namespace pvdb::apps {

void MapperCliOptions::add_to(CLI::App& cmd) {
  app_ = &cmd;
  cmd.add_option(
         "--preset", preset,
         "none | released: the authors' released settings (hungarian, released threshold and "
         "vote, carving, 0.15 m truncation, depth <= 8 m, 0.5x input, every 10th frame, "
         "Gaussian outliers at 90 %, no segment minimum) for every option not given")
      ->check(CLI::IsMember({"none", "released"}))
      ->capture_default_str();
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
  cmd.add_option(
         "--association", association,
         "lap (gated LAP with birth costs) | hungarian (the paper) | greedy (PanopticFusion)")
      ->capture_default_str();
  cmd.add_option("--birth-iou", base.association.lap.birth_iou,
                 "lap: score a match must exceed, else a new instance")
      ->capture_default_str();
  cmd.add_option("--class-weight", base.association.lap.class_weight,
                 "lap: discount of the score for class disagreement, in [0, 1]")
      ->capture_default_str();
  cmd.add_option(
         "--containment", base.association.lap.containment,
         "lap: share of a detection inside a target matched this frame that joins it (0 = off)")
      ->capture_default_str();
  cmd.add_option("--parted-ratio", base.association.lap.parted_ratio,
                 "lap: a part joins its target when the target was seen whole more than this many "
                 "times as often as in parts")
      ->capture_default_str();
  cmd.add_option("--part-min-whole", base.association.lap.part_min_whole,
                 "lap: a part joins only a target matched whole in at least this many frames (a "
                 "young target may hold two objects: its part starts an instance)")
      ->check(non_negative_number())
      ->capture_default_str();
  cmd.add_option("--young-frames", base.association.lap.young_frames,
                 "lap: targets matched in fewer frames since their birth are scored by voxel "
                 "counts, not instance weights (0 = none)")
      ->check(non_negative_number())
      ->capture_default_str();
  cmd.add_option("--established-votes", base.association.lap.established_votes,
                 "lap: votes at which a voxel's instance weight counts as established (the cap of "
                 "the weight tallies)")
      ->capture_default_str();
  cmd.add_option("--lap-union", lap_union,
                 "lap: IoU union over what the map knows (known: mapped detection voxels, target "
                 "voxels at labelled pixels) | weighted (those voxels by their capped instance "
                 "weights) | all (every visible voxel, as hungarian)")
      ->capture_default_str();
  cmd.add_option("--merge-margin", base.merge.union_margin,
                 "merging: IoU by which a detection's union of two instances must beat either part")
      ->capture_default_str();
  cmd.add_option("--merge-deficit", base.merge.deficit_share,
                 "merging: ... or the share of the best part's shortfall from IoU 1 that the union "
                 "must close (0 = off)")
      ->capture_default_str();
  cmd.add_option("--merge-min-frames", base.merge.min_matched_frames,
                 "merging: frames each instance must have been matched in")
      ->capture_default_str();
  cmd.add_option("--merge-min-age", base.merge.min_age_frames,
                 "merging: ... or sequence frames since each instance was first seen (0 = off)")
      ->check(non_negative_number())
      ->capture_default_str();
  cmd.add_option("--merge-min-together", base.merge.min_together,
                 "merging: frames in which one detection covered both instances, at least")
      ->check(positive_number())
      ->capture_default_str();
  cmd.add_option("--merge-apart-ratio", base.merge.apart_ratio,
                 "merging: covered-together frames must reach this many times the frames the two "
                 "instances were matched apart")
      ->capture_default_str();
  cmd.add_option("--merge-count-touching", base.merge.count_touching_apart,
                 "merging: count the frames apart whose two detections touched (shared a voxel "
                 "face) against a merge too (false: a split's touching pieces do not)")
      ->capture_default_str();
  cmd.add_option("--merge-min-contact", base.merge.min_contact_share,
                 "merging: share of the smaller instance's face contacts with other instances "
                 "that must be with the larger one (0 = off)")
      ->capture_default_str();
  cmd.add_option("--merge-unexcluded", base.merge.contact_unless_unexcluded,
                 "merging: a pair of one class never matched apart, never with one carried by a "
                 "detection while the other was in view outside it, and mostly covered by "
                 "detections carrying one of them, needs no contact share")
      ->capture_default_str();
  cmd.add_option("--absorb-fragments", base.absorb_fragments,
                 "lap: after the last frame, merge each instance at most --fragment-frames later "
                 "frames matched into the instance of its class it touches most")
      ->capture_default_str();
  cmd.add_option("--fragment-frames", base.fragment_frames,
                 "lap: absorb instances matched in at most this many frames after their first")
      ->check(non_negative_number())
      ->capture_default_str();
  cmd.add_option("--fragment-inside", base.fragment_inside,
                 "lap: a fragment born from a detection with at least this share of its voxels on "
                 "one instance is absorbed into that one whatever its class (0 = same class only)")
      ->capture_default_str();
  cmd.add_option("--split-share", base.split_share,
                 "lap: after the last frame, give each separate 3D piece of an instance holding at "
                 "least this share of its voxels an id of its own (0 = off)")
      ->capture_default_str();
  cmd.add_option("--split-min-apart", base.split_min_apart,
                 "lap: split only instances with at least this many frames whose part lay apart "
                 "from the detection matching them")
      ->check(non_negative_number())
      ->capture_default_str();
  cmd.add_option("--split-min-apart-share", base.split_min_apart_share,
                 "lap: ... and only when those frames are at least this share of the frames that "
                 "matched the instance")
      ->capture_default_str();
  cmd.add_option("--merge", merge, "Online merging of instances: auto (on for lap) | on | off")
      ->capture_default_str();
  cmd.add_option("--vote-weight", vote_weight,
                 "Eq. 1 vote weight w: one (released code) | tsdf (the voxel's TSDF weight)")
      ->capture_default_str();
  cmd.add_option("--likelihood", likelihood, "iou | bhattacharyya")->capture_default_str();
  cmd.add_option("--threshold", threshold,
                 "hungarian: paper (1/candidates) | detections (1/D) | released (0.25/D) | a value")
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
                 "Smaller segments (full-resolution pixels) are ignored")
      ->capture_default_str();
  cmd.add_option("--class-threshold", base.class_threshold, "Eq. 2 theta: winning class share, else void")
      ->capture_default_str();
  cmd.add_option("--weighting", weighting,
                 "Scans: weight of a point's observation: constant (vdbfusion) | linear (drop-off "
                 "behind the surface, voxblox)")
      ->capture_default_str();
  cmd.add_option("--point-integrator", point_integrator,
                 "Scans: merged (the points in one voxel and segment as one ray of their mean, "
                 "weighted by their count, as voxblox's merged integrator) | simple (a ray per "
                 "point, as vdbfusion)")
      ->capture_default_str();
  cmd.add_option("--min-segment-points", base.min_segment_points,
                 "Scans: segments with fewer points are ignored")
      ->capture_default_str();
  cmd.add_flag("--released-vote", released_vote, "Eq. 1 flip sets W := w - W as in the released code");
}

MapperOptions MapperCliOptions::resolve() const {
  MapperCliOptions c = *this;
  if (released_preset()) {
    // The released code's configuration (as reviewed line by line against the paper's code).
    auto unset = [this](const char* flag) { return !app_ || app_->count(flag) == 0; };
    if (unset("--carve")) c.base.carve = true;
    if (unset("--truncation")) c.base.truncation = 0.15;
    if (unset("--depth-max")) c.base.depth_max = 8.0;
    if (unset("--scale") && unset("--pixel-stride")) c.base.scale = 0.5;
    if (unset("--outliers")) c.outliers = "gaussian";
    if (unset("--gaussian-confidence")) c.base.outliers.gaussian_confidence = 0.90;
    if (unset("--association")) c.association = "hungarian";
    if (unset("--threshold")) c.threshold = "released";
    if (unset("--released-vote")) c.released_vote = true;
    if (unset("--min-segment-pixels")) c.base.min_segment_pixels = 0;
  }
  return c.resolve_as_given();
}

MapperOptions MapperCliOptions::resolve_as_given() const {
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
  if (!(o.association.lap.class_weight >= 0 && o.association.lap.class_weight <= 1))
    throw std::invalid_argument("--class-weight must be in [0, 1]");
  if (!(o.association.lap.birth_iou >= 0 && o.association.lap.birth_iou < 1))
    throw std::invalid_argument("--birth-iou must be in [0, 1)");
  if (!(o.association.lap.parted_ratio >= 0))
    throw std::invalid_argument("--parted-ratio must be non-negative");
  if (!(o.association.lap.established_votes > 0) ||
      !std::isfinite(o.association.lap.established_votes))
    throw std::invalid_argument("--established-votes must be a positive number");
  if (!(o.association.lap.containment >= 0))
    throw std::invalid_argument("--containment must be non-negative");
  if (!(o.merge.apart_ratio >= 0))
    throw std::invalid_argument("--merge-apart-ratio must be non-negative");
  if (!(o.merge.deficit_share >= 0 && o.merge.deficit_share < 1))
    throw std::invalid_argument("--merge-deficit must be in [0, 1)");
  if (!(o.merge.min_contact_share >= 0 && o.merge.min_contact_share <= 1))
    throw std::invalid_argument("--merge-min-contact must be in [0, 1]");
  if (!(o.fragment_inside >= 0 && o.fragment_inside <= 1))
    throw std::invalid_argument("--fragment-inside must be in [0, 1]");
  if (!(o.split_min_apart_share >= 0 && o.split_min_apart_share <= 1))
    throw std::invalid_argument("--split-min-apart-share must be in [0, 1]");
  if (!(o.split_share >= 0 && o.split_share <= 1))
    throw std::invalid_argument("--split-share must be in [0, 1]");
  if (merge != "auto" && merge != "on" && merge != "off")
    throw std::invalid_argument("--merge must be auto, on or off, not '" + merge + "'");
  o.merge_instances =
      merge == "on" || (merge == "auto" && o.association.method == association::Method::kLap);
  if (vote_weight != "one" && vote_weight != "tsdf")
    throw std::invalid_argument("--vote-weight must be one or tsdf, not '" + vote_weight + "'");
  o.tsdf_vote_weight = vote_weight == "tsdf";
  if (lap_union != "known" && lap_union != "weighted" && lap_union != "all")
    throw std::invalid_argument("--lap-union must be known, weighted or all, not '" + lap_union +
                                "'");
  o.association.lap.known_union = lap_union != "all";
  o.association.lap.weighted_iou = lap_union == "weighted";
  o.point_weighting = parse_point_weighting(weighting);
  o.point_integrator = parse_point_integrator(point_integrator);
  if (o.min_segment_points < 0)
    throw std::invalid_argument("--min-segment-points must be non-negative");
  return o;
}

}  // namespace pvdb::apps
