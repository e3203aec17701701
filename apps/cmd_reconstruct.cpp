// panopticvdb reconstruct: integrate a posed RGB-D sequence (optionally with 2D panoptic
// segmentations) or a posed point-cloud sequence (KITTI / SemanticKITTI, points/*.ply; optionally
// with per-point labels) into a map; write map.vdb, mesh.ply, report.json (+ instances.json).
// One frame loop serves both: only reading a frame and handing it to the Mapper differ.
// With --checkpoint-every N it keeps OUT/checkpoint/ (map.vdb + checkpoint.json) from which
// --resume continues a killed run to the same outputs; --max-voxels stops a runaway map.
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>

#include "apps/commands.h"
#include "apps/huge_pages.h"
#include "apps/options.h"
#include "engine/mapper.h"
#include "io/atomic_file.h"
#include "io/error.h"
#include "io/ply.h"
#include "io/point_rig.h"
#include "io/point_sequence.h"
#include "io/segmentation_reader.h"
#include "io/sequence.h"

namespace pvdb::apps {
namespace fs = std::filesystem;

namespace {

struct ReconstructArgs {
  std::string sequence, out;
  std::vector<std::string> rig_sensors;  // --rig-sensor: more range sensors of the same rig
  MapperCliOptions mapper;
  SequenceOptions layout;
  PointSequenceOptions points;  // --poses, --min-range, --max-range (and --categories)
  int frame_step = 1, max_frames = 0, threads = 0;
  bool skip_bad_frames = false;
  bool preload = false;  // read every frame before integrating the first
  std::string segmentation = "none", segmentation_dir, categories, label_map;
  std::string mesh_color = "rgb";
  std::string frame_log;
  int checkpoint_every = 0;
  std::size_t max_voxels = 0;
  bool resuming = false;
  std::string resume;  // directory holding checkpoint/; empty = --out
};

// Resident set size of this process from /proc/self/statm (0 where that file is missing).
std::size_t resident_bytes() {
  std::ifstream statm("/proc/self/statm");
  std::size_t pages_total = 0, pages_resident = 0;
  statm >> pages_total >> pages_resident;
  return pages_resident * static_cast<std::size_t>(::sysconf(_SC_PAGESIZE));
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The sequence being reconstructed: RGB-D images or range scans, with what the frame loop asks
// of either.
struct Input {
  std::optional<Sequence> images;
  std::optional<PointRig> scans;  // one sensor, or a rig's merged in time order

  static Input open(const ReconstructArgs& a) {
    Input in;
    if (PointSequence::detect(a.sequence)) {
      PointSequenceOptions o = a.points;
      o.categories = a.categories;
      std::vector<fs::path> dirs{a.sequence};
      dirs.insert(dirs.end(), a.rig_sensors.begin(), a.rig_sensors.end());
      in.scans = PointRig::open(dirs, o);
    } else {
      if (!a.rig_sensors.empty())
        throw InputError(a.sequence,
                         "--rig-sensor merges range sensors; this is not a point-cloud layout");
      in.images = Sequence::open(a.sequence, a.layout);
    }
    return in;
  }
  std::size_t size() const { return scans ? scans->size() : images->size(); }
  int frame_number(std::size_t i) const {
    return scans ? scans->frame_number(i) : images->frame_number(i);
  }
  // Frame i's position among its own sensor's frames (--frame-step counts these).
  std::size_t index_in_sensor(std::size_t i) const { return scans ? scans->index_in_sensor(i) : i; }
  std::string pose_source(int number) const {
    return scans ? scans->pose_source(number) : images->pose_source(number);
  }
  const char* layout() const {
    return scans ? to_string(scans->layout()) : to_string(images->layout());
  }
};

// The options that decide a run's outputs, under their command-line flags (--truncation as
// given, 0 = 3 voxels), then the mapper's own option record. A resumed run must give the same;
// --threads, --checkpoint-every, --max-voxels, --frame-log and --resume may change.
nlohmann::ordered_json run_options(const ReconstructArgs& a, const MapperOptions& o) {
  const association::AssociationOptions& as = o.association;
  nlohmann::ordered_json rig = nlohmann::ordered_json::array();
  for (const std::string& dir : a.rig_sensors) rig.push_back(fs::weakly_canonical(dir).string());
  return {{"--sequence", fs::weakly_canonical(a.sequence).string()},
          {"--rig-sensor", rig},
          {"--frame-step", a.frame_step},
          {"--tum-camera", a.layout.tum_camera},
          {"--max-time-diff", a.layout.max_time_diff},
          {"--poses", a.points.poses_file},
          {"--min-range", a.points.min_range},
          {"--max-range", a.points.max_range},
          {"--max-frames", a.max_frames},
          {"--skip-bad-frames", a.skip_bad_frames},
          {"--segmentation", a.segmentation},
          {"--segmentation-dir", a.segmentation_dir},
          {"--categories", a.categories},
          {"--label-map", a.label_map},
          {"--color", a.mesh_color},
          {"--voxel-size", o.voxel_size},
          {"--truncation", o.truncation},
          {"--no-color", !o.with_color},
          {"--scale", o.scale},  // also --pixel-stride
          {"--depth-min", o.depth_min},
          {"--depth-max", o.depth_max},
          {"--max-weight", o.max_weight},
          {"--carve", o.carve},
          {"--label-band", o.label_band},
          {"--association", association::to_string(as.method)},
          {"--likelihood", association::to_string(as.likelihood)},
          {"--threshold", {association::to_string(as.rule), as.value}},
          {"--threshold-multiplier", as.multiplier},
          {"--greedy-iou", as.greedy_iou},
          {"--outliers", association::to_string(o.outliers.filter)},
          {"--dbscan-min-cluster", o.outliers.dbscan_min_cluster},
          {"--gaussian-confidence", o.outliers.gaussian_confidence},
          {"--min-segment-pixels", o.min_segment_pixels},
          {"--min-segment-points", o.min_segment_points},
          {"--weighting", to_string(o.point_weighting)},
          {"--point-integrator", to_string(o.point_integrator)},
          {"--class-threshold", o.class_threshold},
          {"--released-vote", o.released_vote},
          {"--birth-iou", as.lap.birth_iou},
          {"--class-weight", as.lap.class_weight},
          {"--containment", as.lap.containment},
          {"--parted-ratio", as.lap.parted_ratio},
          {"--part-min-whole", as.lap.part_min_whole},
          {"--young-frames", as.lap.young_frames},
          {"--established-votes", as.lap.established_votes},
          {"--merge", o.merge_instances},
          {"--merge-margin", o.merge.union_margin},
          {"--merge-deficit", o.merge.deficit_share},
          {"--merge-min-frames", o.merge.min_matched_frames},
          {"--merge-min-age", o.merge.min_age_frames},
          {"--merge-min-together", o.merge.min_together},
          {"--merge-apart-ratio", o.merge.apart_ratio},
          {"--merge-count-touching", o.merge.count_touching_apart},
          {"--merge-min-contact", o.merge.min_contact_share},
          {"--merge-unexcluded", o.merge.contact_unless_unexcluded},
          {"--absorb-fragments", o.absorb_fragments},
          {"--fragment-inside", o.fragment_inside},
          {"--split-share", o.split_share},
          {"--split-min-apart", o.split_min_apart},
          {"--split-min-apart-share", o.split_min_apart_share},
          {"--vote-weight", o.tsdf_vote_weight ? "tsdf" : "one"},
          {"--lap-union", association::lap_union_name(as.lap)},
          {"mapper", o.to_json()}};
}

// "--flag (X in `where`, Y now)" for every entry of `now` that `saved` lacks or holds
// differently; the mapper record only counts when no flag differs.
std::string option_differences(const nlohmann::json& saved, const nlohmann::ordered_json& now,
                               const std::string& where) {
  std::string flags, mapper;
  for (const auto& [key, value] : now.items()) {
    const nlohmann::json mine = nlohmann::json::parse(value.dump());
    const bool same = saved.contains(key) && saved.at(key) == mine;
    if (same) continue;
    if (key == "mapper") {
      mapper = "the mapper options (" + (saved.contains(key) ? saved.at(key).dump() : "none") +
               " in " + where + ", " + mine.dump() + " now)";
      continue;
    }
    if (!flags.empty()) flags += ", ";
    flags += key + " (" + (saved.contains(key) ? saved.at(key).dump() : "absent") + " in " + where +
             ", " + mine.dump() + " now)";
  }
  return flags.empty() ? mapper : flags;
}

// Writes OUT/checkpoint/{map.vdb,checkpoint.json} atomically as a whole. Throws InputError
// (write errors, disk full) leaving the previous checkpoint intact.
DirectorySwap write_checkpoint(const fs::path& out, const Mapper& mapper,
                               const nlohmann::ordered_json& state) {
  const fs::path fresh = out / ".checkpoint.tmp";
  std::error_code ec;
  fs::remove_all(fresh, ec);  // left by a run killed while writing
  fs::create_directory(fresh, ec);
  if (ec)
    throw InputError(fresh.string(), "cannot create the checkpoint directory: " + ec.message());
  try {
    mapper.save(fresh / "map.vdb");
    write_text_atomically(fresh / "checkpoint.json", state.dump(1) + "\n");
  } catch (...) {
    fs::remove_all(fresh, ec);
    throw;
  }
  return replace_directory(fresh, out / "checkpoint");
}

// Throws InputError naming `file` unless the run recorded there (`saved` options, `saved_frames`
// in the sequence and `saved_selected` chosen) is this one; `run` names it in the message, e.g.
// "interrupted run" / "checkpoint" or "finished run".
void require_same_run(const fs::path& file, const nlohmann::json& saved,
                      const nlohmann::ordered_json& options, const nlohmann::json& saved_frames,
                      std::size_t saved_selected, std::size_t in_sequence, std::size_t selected,
                      const std::string& run, const std::string& record) {
  const std::string diff = option_differences(saved, options, "the " + record);
  if (!diff.empty())
    throw InputError(file.string(), "options differ from the " + run + "'s: " + diff);
  if (saved_frames.get<std::size_t>() != in_sequence || saved_selected != selected)
    throw InputError(file.string(), "the sequence changed since the " + record + " (" +
                                        saved_frames.dump() + " frames then, " +
                                        std::to_string(in_sequence) + " now)");
}

// checkpoint.json of `dir` (a --resume directory) after checking that it belongs to this run:
// same options, same sequence length and frame selection; nullopt when there is none (after
// recovering one that a kill left aside mid-swap).
std::optional<nlohmann::json> read_checkpoint(const fs::path& dir,
                                              const nlohmann::ordered_json& options,
                                              std::size_t in_sequence, std::size_t selected) {
  recover_replaced_directory(dir / "checkpoint");
  const fs::path file = dir / "checkpoint" / "checkpoint.json";
  std::ifstream in(file);
  if (!in) return std::nullopt;
  nlohmann::json c;
  try {
    c = nlohmann::json::parse(in);
    require_same_run(file, c.at("options"), options, c.at("frames_in_sequence"),
                     c.at("frames_selected").get<std::size_t>(), in_sequence, selected,
                     "interrupted run", "checkpoint");
    if (c.at("next_position").get<std::size_t>() > selected)
      throw InputError(file.string(), "next_position lies beyond the selected frames");
  } catch (const nlohmann::json::exception& e) {
    throw InputError(file.string(), std::string("malformed checkpoint: ") + e.what());
  }
  return c;
}

// True when OUT/report.json is the finished run of these options on this frame selection
// (report.json moves into place last); throws InputError when it is another run's.
bool finished_before(const fs::path& out, const nlohmann::ordered_json& options,
                     std::size_t in_sequence, std::size_t selected) {
  const fs::path file = out / "report.json";
  std::ifstream in(file);
  if (!in) return false;
  try {
    const nlohmann::json r = nlohmann::json::parse(in);
    if (!r.contains("run_options"))
      throw InputError(file.string(),
                       "finished outputs of a run that recorded no options; "
                       "remove them or write elsewhere");
    require_same_run(file, r.at("run_options"), options, r.at("frames").at("in_sequence"),
                     r.at("frames").at("selected").get<std::size_t>(), in_sequence, selected,
                     "finished run", "finished run");
  } catch (const nlohmann::json::exception& e) {
    throw InputError(file.string(), std::string("malformed report: ") + e.what());
  }
  return true;
}

void run(const ReconstructArgs& a) {
  const auto t_start = std::chrono::steady_clock::now();
  std::unique_ptr<tbb::global_control> threads;
  if (a.threads > 0)
    threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, a.threads);
  if (a.frame_step < 1) throw InputError("--frame-step", "must be at least 1");
  MapperOptions options = a.mapper.resolve();
  const MeshColor mesh_color = parse_mesh_color(a.mesh_color);

  const Input input = Input::open(a);
  if (input.images && input.images->unmatched_frames() > 0) {
    const Sequence& seq = *input.images;
    std::cerr << "note: " << a.sequence << ": " << seq.unmatched_frames()
              << " depth frames have no colour image or pose within " << a.layout.max_time_diff
              << " s and are left out\n";
  }
  if (input.scans) {
    options.with_color = false;  // scans carry no colour
  } else if (options.with_color && !input.images->has_color()) {
    const Sequence& seq = *input.images;
    const char* missing = seq.layout() == SequenceLayout::kScanNet ? "no color/ folder"
                          : seq.layout() == SequenceLayout::kSevenScenes
                              ? "no frame-*.color.* files"
                          : seq.layout() == SequenceLayout::kReplica ? "no results/frame*.jpg files"
                                                                     : "no colour files";
    std::cerr << "warning: " << a.sequence << ": no colour images (" << missing
              << "), integrating depth only\n";
    options.with_color = false;
  }
  std::unique_ptr<SegmentationReader> segmentation;
  bool point_labels = false;  // --segmentation points
  if (input.images) {
    if (a.segmentation == "points")
      throw InputError(
          "--segmentation",
          "points needs a point-cloud sequence (KITTI velodyne/ or points/ + pose/), not " +
              std::string(to_string(input.images->layout())) + " images");
    segmentation = open_segmentation_reader(a.segmentation, input.images->root(),
                                            a.segmentation_dir, a.categories, a.label_map);
  } else if (a.segmentation == "points") {
    if (!input.scans->has_labels())
      throw InputError(a.sequence,
                       "--segmentation points needs per-point labels (a labels/ folder, or a "
                       "'label' property in the PLY scans)");
    point_labels = true;
  } else if (a.segmentation != "none") {
    throw InputError("--segmentation",
                     "a point-cloud sequence takes none or points, not '" + a.segmentation + "'");
  }
  const bool labelled = segmentation || point_labels;
  const fs::path out(a.out);
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec || !fs::is_directory(out)) throw InputError(out.string(), "cannot create output directory");
  if (::access(out.c_str(), W_OK) != 0) throw InputError(out.string(), "output directory is not writable");

  Mapper mapper(options);
  std::vector<std::size_t> indices;
  for (std::size_t i = 0; i < input.size(); ++i)
    if (input.index_in_sensor(i) % a.frame_step == 0) indices.push_back(i);
  if (a.max_frames > 0 && indices.size() > static_cast<std::size_t>(a.max_frames)) indices.resize(a.max_frames);

  const bool progress = ::isatty(STDERR_FILENO);
  FrameStats sum;
  double read_ms = 0;
  int integrated = 0, skipped_pose = 0, skipped_bad = 0, warnings = 0, printed_warnings = 0;
  std::size_t non_finite_points = 0, out_of_range_points = 0;  // scans: points left out
  nlohmann::json per_frame = nlohmann::json::array();
  std::string frame_log =
      "frame,read_ms,preprocess_ms,band_ms,integrate_ms,associate_ms,vote_ms,band_leaves,valid_"
      "pixels,"
      "observed_voxels,leaves,rss_bytes\n";
  // Resume: the checkpoint's map and counters, then on from its position.
  const nlohmann::ordered_json run_opts = run_options(a, options);
  std::size_t first = 0;
  double earlier_loop_s = 0, checkpoint_ms = 0;
  int checkpoints = 0;
  DirectorySwap swap = DirectorySwap::kExchange;
  // --resume is idempotent: a checkpoint continues, a finished run is left as it is, and with
  // neither the run starts afresh; the same command line serves every restart.
  const fs::path from = a.resume.empty() ? out : fs::path(a.resume);
  std::optional<nlohmann::json> checkpoint;
  if (a.resuming) {
    checkpoint = read_checkpoint(from, run_opts, input.size(), indices.size());
    if (!checkpoint && finished_before(out, run_opts, input.size(), indices.size())) {
      std::printf("already complete: %s holds this run's finished outputs; nothing rewritten\n",
                  out.string().c_str());
      return;
    }
    if (!checkpoint)
      std::cerr << "note: " << (from / "checkpoint").string()
                << ": no checkpoint and no finished outputs, starting afresh\n";
  }
  if (checkpoint) {
    const nlohmann::json& c = *checkpoint;
    mapper = Mapper::resume(from / "checkpoint" / "map.vdb", options);
    try {
      first = c.at("next_position").get<std::size_t>();
      const nlohmann::json& n = c.at("counters");
      integrated = n.at("integrated").get<int>();
      skipped_pose = n.at("skipped_pose").get<int>();
      skipped_bad = n.at("skipped_bad_input").get<int>();
      warnings = n.at("segmentation_warnings").get<int>();
      printed_warnings = n.at("printed_warnings").get<int>();
      non_finite_points = n.value("non_finite_points", std::size_t{0});
      out_of_range_points = n.value("out_of_range_points", std::size_t{0});
      const nlohmann::json& t = c.at("timings_ms");
      read_ms = t.at("read").get<double>();
      sum.preprocess_ms = t.at("preprocess").get<double>();
      sum.band_ms = t.at("band").get<double>();
      sum.integrate_ms = t.at("integrate").get<double>();
      sum.associate_ms = t.at("associate").get<double>();
      sum.vote_ms = t.at("vote").get<double>();
      earlier_loop_s = c.at("loop_seconds").get<double>();
      per_frame = c.at("per_frame");
      frame_log = c.at("frame_log").get<std::string>();
    } catch (const nlohmann::json::exception& e) {
      throw InputError((from / "checkpoint" / "checkpoint.json").string(),
                       std::string("malformed checkpoint: ") + e.what());
    }
  }
  const auto t_loop = std::chrono::steady_clock::now();
  // Everything the frames after position `next` depend on, besides the map itself.
  auto checkpoint_state = [&](std::size_t next) {
    return nlohmann::ordered_json{
        {"format", 1},
        {"next_position", next},
        {"next_frame", next < indices.size() ? input.frame_number(indices[next]) : -1},
        {"frames_in_sequence", input.size()},
        {"frames_selected", indices.size()},
        {"counters",
         {{"integrated", integrated},
          {"skipped_pose", skipped_pose},
          {"skipped_bad_input", skipped_bad},
          {"segmentation_warnings", warnings},
          {"printed_warnings", printed_warnings},
          {"non_finite_points", non_finite_points},
          {"out_of_range_points", out_of_range_points}}},
        {"timings_ms",
         {{"read", read_ms},
          {"preprocess", sum.preprocess_ms},
          {"band", sum.band_ms},
          {"integrate", sum.integrate_ms},
          {"associate", sum.associate_ms},
          {"vote", sum.vote_ms}}},
        {"loop_seconds", earlier_loop_s + seconds_since(t_loop)},
        {"options", run_opts},
        {"per_frame", per_frame},
        {"frame_log", frame_log}};
  };
  // Frames are read and decoded ahead, in parallel, by a bounded pipeline (a few frames in
  // flight); everything that changes the map or prints runs in frame order in the last stage,
  // so outputs and messages are those of a plain loop, whatever the thread count.
  struct ReadFrame {
    std::size_t position = 0;
    FrameData data;  // images
    SegmentationFrame seg;
    PointFrameData scan;       // scans, with their segmentation
    std::exception_ptr error;  // what reading the frame threw, raised in order
    double read_ms = 0;
  };
  const SegmentationReader* seg_reader = segmentation.get();
  auto read_frame = [&](std::size_t n) {
    auto f = std::make_shared<ReadFrame>();
    f->position = n;
    const auto t0 = std::chrono::steady_clock::now();
    try {
      if (input.scans) {
        f->scan = input.scans->load(indices[n], point_labels);
      } else {
        const Sequence& seq = *input.images;
        f->data = seq.load(indices[n], options.with_color);
        if (seg_reader && f->data.pose.status == PoseStatus::kValid)
          f->seg = seg_reader->read(f->data.number, seq.depth_intrinsics(), seq.color_intrinsics());
      }
    } catch (...) {  // raised in order by the last stage
      f->error = std::current_exception();
    }
    f->read_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return f;
  };
  auto integrate_frame = [&](ReadFrame& f) {
    const std::size_t n = f.position;
    const int number = input.frame_number(indices[n]);
    if (f.error) {
      try {
        std::rethrow_exception(f.error);
      } catch (const InputError& e) {
        if (!a.skip_bad_frames) throw;
        std::cerr << "warning: " << e.what() << ", frame skipped\n";
        ++skipped_bad;
        return;
      }
    }
    const Pose& pose = input.scans ? f.scan.pose : f.data.pose;
    const std::vector<std::string>& frame_warnings =
        input.scans ? f.scan.segmentation.warnings : f.seg.warnings;
    if (pose.status != PoseStatus::kValid) {
      std::cerr << "warning: " << input.pose_source(number) << ": " << to_string(pose.status)
                << ", frame skipped\n";
      ++skipped_pose;
      return;
    }
    for (const auto& w : frame_warnings) {
      ++warnings;
      if (printed_warnings++ < 20) std::cerr << "warning: " << w << "\n";
    }
    const double frame_read_ms = f.read_ms;
    read_ms += frame_read_ms;
    // The two sensor front ends: images or scans into the one Mapper.
    FrameStats s;
    if (input.scans) {
      non_finite_points += f.scan.non_finite;
      out_of_range_points += f.scan.out_of_range;
      PointFrameInput in;
      in.frame_number = number;
      in.points = std::move(f.scan.points);
      in.sensor_to_world = pose.camera_to_world;
      in.segmentation = point_labels ? &f.scan.segmentation : nullptr;
      // Isolated: while it waits for its own parallel work this thread takes no read task.
      s = tbb::this_task_arena::isolate([&] { return mapper.integrate(in); });
    } else {
      FrameInput in;
      in.frame_number = number;
      in.depth = f.data.depth;
      in.color = f.data.color;
      in.intrinsics = input.images->depth_intrinsics();
      in.camera_to_world = pose.camera_to_world;
      in.segmentation = segmentation ? &f.seg : nullptr;
      s = tbb::this_task_arena::isolate([&] { return mapper.integrate(in); });
    }
    ++integrated;
    sum.preprocess_ms += s.preprocess_ms;
    sum.band_ms += s.band_ms;
    sum.integrate_ms += s.integrate_ms;
    sum.associate_ms += s.associate_ms;
    sum.vote_ms += s.vote_ms;
    if (!a.frame_log.empty()) {
      char line[320];
      std::snprintf(line, sizeof line, "%d,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%zu,%zu,%zu,%zu,%zu\n", number,
                    frame_read_ms, s.preprocess_ms, s.band_ms, s.integrate_ms, s.associate_ms, s.vote_ms,
                    s.band_leaves, s.valid_pixels, mapper.observed_voxel_count(), mapper.leaf_count(),
                    resident_bytes());
      frame_log += line;
    }
    if (labelled) {
      per_frame.push_back({{"frame", number},
                           {"detections", s.detections},
                           {"targets", s.targets},
                           {"matches", s.matches},
                           {"new_ids", s.new_instances},
                           {"merges", s.merges},
                           {"stuff_segments", s.stuff_segments},
                           {"outlier_voxels", s.outlier_voxels},
                           {"warnings", frame_warnings.size()}});
    }
    const std::size_t allocated = mapper.leaf_count() * 512;
    if (a.max_voxels > 0 && allocated > a.max_voxels) {
      throw InputError(input.pose_source(number),
                       "the map grew to " + std::to_string(allocated) +
                           " allocated voxels, over --max-voxels " + std::to_string(a.max_voxels) +
                           " (runaway pose?); run stopped, no map written");
    }
    if (a.checkpoint_every > 0 && integrated % a.checkpoint_every == 0) {
      const auto tc = std::chrono::steady_clock::now();
      swap = write_checkpoint(out, mapper, checkpoint_state(n + 1));
      checkpoint_ms += seconds_since(tc) * 1000;
      ++checkpoints;
    }
    if (progress) {
      const double el = seconds_since(t_loop), fps = (n + 1 - first) / el;
      std::fprintf(stderr, "\rframe %zu/%zu  %.1f frames/s  ETA %.0f s   ", n + 1, indices.size(),
                   fps, (indices.size() - n - 1) / fps);
    }
  };
  // No exception may leave the pipeline: TBB would drop the frames in flight without destroying
  // them. The last stage keeps the first one, the first stage stops reading, and the frames
  // already read pass through unprocessed; it is rethrown once the pipeline has drained.
  std::size_t next_to_read = first;
  std::atomic<bool> stop_reading{false};
  std::exception_ptr failure;
  const std::size_t in_flight =
      2 * static_cast<std::size_t>(tbb::this_task_arena::max_concurrency());
  if (a.preload) {
    std::vector<std::shared_ptr<ReadFrame>> frames(indices.size() - first);
    tbb::parallel_for(first, indices.size(),
                      [&](std::size_t n) { frames[n - first] = read_frame(n); });
    for (std::shared_ptr<ReadFrame>& f : frames) {
      integrate_frame(*f);
      f.reset();
    }
  } else {
    tbb::parallel_pipeline(
        in_flight,
        tbb::make_filter<void, std::size_t>(tbb::filter_mode::serial_in_order,
                                            [&](tbb::flow_control& fc) -> std::size_t {
                                              if (!stop_reading && next_to_read < indices.size())
                                                return next_to_read++;
                                              fc.stop();
                                              return 0;
                                            }) &
            tbb::make_filter<std::size_t, std::shared_ptr<ReadFrame>>(tbb::filter_mode::parallel,
                                                                      read_frame) &
            tbb::make_filter<std::shared_ptr<ReadFrame>, void>(
                tbb::filter_mode::serial_in_order, [&](const std::shared_ptr<ReadFrame>& f) {
                  if (failure) return;
                  try {
                    integrate_frame(*f);
                  } catch (...) {
                    failure = std::current_exception();
                    stop_reading = true;
                  }
                }));
  }
  if (failure) std::rethrow_exception(failure);
  if (progress) std::fprintf(stderr, "\n");
  if (integrated == 0) throw InputError(a.sequence, "no frame could be integrated");
  const double loop_s = earlier_loop_s + seconds_since(t_loop);
  if (!a.frame_log.empty()) write_text_atomically(a.frame_log, frame_log);

  const Mapper::FinishCounts finished = mapper.finish();
  auto t0 = std::chrono::steady_clock::now();
  const Mesh mesh = mapper.mesh(mesh_color);
  const double mesh_ms = seconds_since(t0) * 1000;
  // The instance table as instances.json lists it (ids that own voxels, and merged ones).
  const nlohmann::json instances = mapper.instances_json();
  const std::size_t listed_instances = instances["instances"].size();
  // Every output is staged, then moved in: a failed write (disk full) keeps all previous outputs.
  const fs::path staging = out / ".outputs.tmp";
  fs::remove_all(staging, ec);
  fs::create_directory(staging, ec);
  if (ec)
    throw InputError(staging.string(), "cannot create the staging directory: " + ec.message());
  // report.json last: present with this run's options, it says every other output is in place.
  std::vector<std::string> outputs{"mesh.ply", "map.vdb"};
  if (labelled) outputs.push_back("instances.json");
  outputs.push_back("report.json");
  try {
    write_ply(staging / "mesh.ply", mesh);
    mapper.save(staging / "map.vdb");
    if (labelled) write_text_atomically(staging / "instances.json", instances.dump(1) + "\n");

    const double k = 1.0 / integrated;
    nlohmann::json report = {
        {"sequence", a.sequence},
        {"rig_sensors", a.rig_sensors},
        {"layout", input.layout()},
        {"options", options.to_json()},
        {"segmentation", a.segmentation},
        {"frame_step", a.frame_step},
        {"threads", a.threads},
        {"preloaded", a.preload},
        {"allocator", allocator_json()},
        {"frames",
         {{"in_sequence", input.size()},
          {"selected", indices.size()},
          {"integrated", integrated},
          {"skipped_pose", skipped_pose},
          {"skipped_bad_input", skipped_bad}}},
        {"segmentation_warnings", warnings},
        {"map",
         {{"observed_voxels", mapper.observed_voxel_count()},
          {"leaves", mapper.leaf_count()},
          {"memory_bytes", mapper.memory_bytes()},
          {"core_memory_bytes", mapper.core_memory_bytes()},
          {"core_bytes_per_allocated_voxel",
           static_cast<double>(mapper.core_memory_bytes()) /
               std::max<std::size_t>(1, mapper.leaf_count() * 512)},
          // As listed in instances.json (ids that own voxels, and merged ones); every id issued.
          {"instances", listed_instances},
          {"instance_ids_issued", mapper.instances().size()},
          {"fragments_absorbed", finished.fragments_absorbed},
          {"pieces_split", finished.pieces_split}}},
        {"mesh", {{"vertices", mesh.vertices.size()}, {"faces", mesh.faces.size()}}},
        {"timings_ms_per_frame",
         {{"read", read_ms * k},
          {"preprocess", sum.preprocess_ms * k},
          {"band", sum.band_ms * k},
          {"integrate", sum.integrate_ms * k},
          {"associate", sum.associate_ms * k},
          {"vote", sum.vote_ms * k}}},
        {"mesh_ms", mesh_ms},
        {"frames_per_second", integrated / loop_s},
        {"total_seconds", seconds_since(t_start)},
        {"per_frame", per_frame},
        {"run_options", run_opts}};
    if (input.scans)
      report["points"] = {{"min_range", input.scans->min_range()},
                          {"max_range", input.scans->max_range()},
                          {"non_finite_dropped", non_finite_points},
                          {"out_of_range_dropped", out_of_range_points}};
    if (checkpoint) report["resumed_at_position"] = first;
    if (checkpoints > 0)
      report["checkpoints"] = {
          {"written", checkpoints},
          {"ms_per_checkpoint", checkpoint_ms / checkpoints},
          {"swap", swap == DirectorySwap::kExchange ? "exchange" : "rename-aside"}};
    write_text_atomically(staging / "report.json", report.dump(1) + "\n");
  } catch (...) {
    fs::remove_all(staging, ec);
    throw;
  }
  for (const std::string& name : outputs) {
    fs::rename(staging / name, out / name, ec);
    if (ec)
      throw InputError((out / name).string(),
                       "cannot move the finished file into place: " + ec.message());
  }
  fs::remove(staging, ec);
  recover_replaced_directory(out / "checkpoint");  // puts a copy a kill left aside back...
  fs::remove_all(out / "checkpoint", ec);          // ...as the finished outputs supersede it
  fs::remove_all(out / ".checkpoint.tmp", ec);
  std::printf(
      "%d frames integrated (%d skipped) in %.1f s, %.1f frames/s; %zu voxels, %zu instances -> "
      "%s\n",
      integrated, skipped_pose + skipped_bad, loop_s, integrated / loop_s,
      mapper.observed_voxel_count(), listed_instances, out.string().c_str());
}

}  // namespace

void add_reconstruct_command(CLI::App& app) {
  auto args = std::make_shared<ReconstructArgs>();
  CLI::App* cmd = app.add_subcommand(
      "reconstruct", "Integrate a posed RGB-D or point-cloud sequence into a panoptic map");
  cmd->add_option("--sequence", args->sequence,
                  "Sequence directory: ScanNet export, 7-Scenes, TUM RGB-D, Replica (NICE-SLAM), "
                  "Redwood / Open3D, KITTI / SemanticKITTI (velodyne/) or point clouds (points/ + "
                  "pose/) layout, detected")
      ->required();
  cmd->add_option("--rig-sensor", args->rig_sensors,
                  "Another range sensor of the same rig (KITTI or point-cloud layout, as "
                  "--sequence; repeatable): its scans join the stream in times.txt order, posed "
                  "in the first sensor's world (KITTI: Tr_0^-1 * pose * Tr_s)");
  cmd->add_option("--poses", args->points.poses_file,
                  "KITTI: poses file (3x4 per line, camera 0) instead of SEQUENCE/poses.txt (for "
                  "every sensor of a rig)");
  cmd->add_option("--min-range", args->points.min_range,
                  "Scans: nearest kept point, metres from the sensor (default KITTI 2, else 0)");
  cmd->add_option("--max-range", args->points.max_range,
                  "Scans: farthest kept point, metres (default KITTI 70, else 0 = no limit)");
  cmd->add_option("--tum-camera", args->layout.tum_camera,
                  "TUM intrinsics: fr1 | fr2 | fr3 | a 3x3 file (default: from the folder name)");
  cmd->add_option("--max-time-diff", args->layout.max_time_diff,
                  "TUM: largest depth-to-colour and depth-to-pose time difference, s (0.02)");
  cmd->add_option("--out", args->out, "Output directory for map.vdb, mesh.ply, report.json (default: --resume DIR)");
  args->mapper.add_to(*cmd);
  cmd->add_option("--frame-step", args->frame_step, "Process every k-th frame");
  cmd->add_option("--max-frames", args->max_frames, "Stop after this many frames (0 = all)");
  cmd->add_option("--threads", args->threads, "Worker threads (0 = all cores)");
  cmd->add_flag("--skip-bad-frames", args->skip_bad_frames, "Warn and skip unreadable frames instead of failing");
  cmd->add_flag("--preload", args->preload,
                "Read and decode every frame before integrating (to time integration alone, as "
                "benchmarks of other libraries do; memory grows with the frames)");
  cmd->add_option("--segmentation", args->segmentation,
                  "none | panoptic | scannet-gt (images) | points (scans' per-point labels)");
  cmd->add_option("--segmentation-dir", args->segmentation_dir, "COCO panoptic directory (default SEQUENCE/panoptic)");
  cmd->add_option("--categories", args->categories,
                  "Categories JSON (default SEQUENCE/panoptic_categories.json; scannet-gt: the 20 "
                  "ScanNet classes; KITTI: SemanticKITTI's 19 train classes through its learning "
                  "map, or with this file its raw semantic ids as the file's ids)");
  cmd->add_option("--label-map", args->label_map, "ScanNet label table TSV (v1 or v2) for scannet-gt");
  cmd->add_option("--color", args->mesh_color, "Mesh vertex colours: rgb | semantic | instance");
  cmd->add_option(
      "--frame-log", args->frame_log,
      "CSV of per-frame stage ms, band leaves, valid pixels, map voxels, leaves, RSS bytes");
  cmd->add_option(
      "--checkpoint-every", args->checkpoint_every,
      "Every N integrated frames, atomically replace OUT/checkpoint/ (map + run state)");
  CLI::Option* resume = cmd->add_option("--resume", args->resume,
                                        "Continue the run checkpointed in DIR/checkpoint/ (default "
                                        "DIR: --out); same options required")
                            ->expected(0, 1);
  cmd->add_option(
      "--max-voxels", args->max_voxels,
      "Stop with an error when the map allocates more voxels (leaves x 512; 0 = no limit)");
  cmd->callback([args, resume, cmd] {
    if (args->mapper.released_preset() && cmd->count("--frame-step") == 0) args->frame_step = 10;
    args->resuming = resume->count() > 0;
    if (args->out.empty()) args->out = args->resume;
    if (args->out.empty()) throw InputError("--out", "required (or --resume DIR)");
    if (args->checkpoint_every < 0)
      throw InputError("--checkpoint-every", "must be 0 (off) or positive");
    run(*args);
  });
}

}  // namespace pvdb::apps
