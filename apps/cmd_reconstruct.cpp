// panopticvdb reconstruct: integrate a posed RGB-D sequence (optionally with 2D panoptic
// segmentations) into a map; write map.vdb, mesh.ply, report.json (+ instances.json).
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include <nlohmann/json.hpp>
#include <tbb/global_control.h>

#include "apps/commands.h"
#include "apps/options.h"
#include "engine/mapper.h"
#include "io/atomic_file.h"
#include "io/error.h"
#include "io/ply.h"
#include "io/segmentation_reader.h"
#include "io/sequence.h"

namespace pvdb::apps {
namespace fs = std::filesystem;

namespace {

struct ReconstructArgs {
  std::string sequence, out;
  MapperCliOptions mapper;
  int frame_step = 1, max_frames = 0, threads = 0;
  bool skip_bad_frames = false;
  std::string segmentation = "none", segmentation_dir, categories, label_map;
  std::string mesh_color = "rgb";
};

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::unique_ptr<SegmentationReader> open_segmentation(const ReconstructArgs& a, const Sequence& seq) {
  if (a.segmentation == "none") return nullptr;
  const fs::path root = seq.root();
  if (a.segmentation == "panoptic") {
    const fs::path dir = a.segmentation_dir.empty() ? root / "panoptic" : fs::path(a.segmentation_dir);
    const fs::path cats = a.categories.empty() ? root / "panoptic_categories.json" : fs::path(a.categories);
    return make_panoptic_reader(dir, CategorySet::read_json(cats.string()));
  }
  if (a.segmentation == "scannet-gt") {
    if (a.label_map.empty()) throw InputError("--label-map", "required with --segmentation scannet-gt");
    const CategorySet cats = a.categories.empty() ? CategorySet::scannet20()
                                                  : CategorySet::read_json(a.categories);
    return make_scannet_gt_reader(root, read_label_table(a.label_map), cats);
  }
  throw InputError("--segmentation", "must be none, panoptic or scannet-gt, not '" + a.segmentation + "'");
}

void run(const ReconstructArgs& a) {
  const auto t_start = std::chrono::steady_clock::now();
  std::unique_ptr<tbb::global_control> threads;
  if (a.threads > 0)
    threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, a.threads);
  if (a.frame_step < 1) throw InputError("--frame-step", "must be at least 1");
  const MapperOptions options = a.mapper.resolve();
  const MeshColor mesh_color = parse_mesh_color(a.mesh_color);

  Sequence seq = Sequence::open(a.sequence);
  auto segmentation = open_segmentation(a, seq);
  const fs::path out(a.out);
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec || !fs::is_directory(out)) throw InputError(out.string(), "cannot create output directory");
  if (::access(out.c_str(), W_OK) != 0) throw InputError(out.string(), "output directory is not writable");

  Mapper mapper(options);
  std::vector<std::size_t> indices;
  for (std::size_t i = 0; i < seq.size(); i += a.frame_step) indices.push_back(i);
  if (a.max_frames > 0 && indices.size() > static_cast<std::size_t>(a.max_frames)) indices.resize(a.max_frames);

  const bool progress = ::isatty(STDERR_FILENO);
  FrameStats sum;
  double read_ms = 0;
  int integrated = 0, skipped_pose = 0, skipped_bad = 0, warnings = 0, printed_warnings = 0;
  nlohmann::json per_frame = nlohmann::json::array();
  const auto t_loop = std::chrono::steady_clock::now();
  for (std::size_t n = 0; n < indices.size(); ++n) {
    const int number = seq.frame_number(indices[n]);
    auto t0 = std::chrono::steady_clock::now();
    FrameData data;
    SegmentationFrame seg;
    try {
      data = seq.load(indices[n], options.with_color);
      if (data.pose.status != PoseStatus::kValid) {
        std::cerr << "warning: " << seq.pose_path(number).string() << ": " << to_string(data.pose.status)
                  << ", frame skipped\n";
        ++skipped_pose;
        continue;
      }
      if (segmentation) seg = segmentation->read(number, seq.depth_intrinsics(), seq.color_intrinsics());
    } catch (const InputError& e) {
      if (!a.skip_bad_frames) throw;
      std::cerr << "warning: " << e.what() << ", frame skipped\n";
      ++skipped_bad;
      continue;
    }
    for (const auto& w : seg.warnings) {
      ++warnings;
      if (printed_warnings++ < 20) std::cerr << "warning: " << w << "\n";
    }
    read_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    FrameInput in;
    in.frame_number = number;
    in.depth = data.depth;
    in.color = data.color;
    in.intrinsics = seq.depth_intrinsics();
    in.camera_to_world = data.pose.camera_to_world;
    in.segmentation = segmentation ? &seg : nullptr;
    const FrameStats s = mapper.integrate(in);
    ++integrated;
    sum.preprocess_ms += s.preprocess_ms;
    sum.band_ms += s.band_ms;
    sum.integrate_ms += s.integrate_ms;
    sum.associate_ms += s.associate_ms;
    sum.vote_ms += s.vote_ms;
    if (segmentation) {
      per_frame.push_back({{"frame", number}, {"detections", s.detections}, {"targets", s.targets},
                           {"matches", s.matches}, {"new_ids", s.new_instances},
                           {"stuff_segments", s.stuff_segments}, {"outlier_voxels", s.outlier_voxels},
                           {"warnings", seg.warnings.size()}});
    }
    if (progress) {
      const double el = seconds_since(t_loop), fps = (n + 1) / el;
      std::fprintf(stderr, "\rframe %zu/%zu  %.1f frames/s  ETA %.0f s   ", n + 1, indices.size(), fps,
                   (indices.size() - n - 1) / fps);
    }
  }
  if (progress) std::fprintf(stderr, "\n");
  if (integrated == 0) throw InputError(a.sequence, "no frame could be integrated");
  const double loop_s = seconds_since(t_loop);

  auto t0 = std::chrono::steady_clock::now();
  const Mesh mesh = mapper.mesh(mesh_color);
  const double mesh_ms = seconds_since(t0) * 1000;
  write_ply(out / "mesh.ply", mesh);
  mapper.save(out / "map.vdb");
  if (segmentation) write_text_atomically(out / "instances.json", mapper.instances_json().dump(1) + "\n");

  const double k = 1.0 / integrated;
  nlohmann::json report = {
      {"sequence", a.sequence},
      {"layout", seq.layout() == SequenceLayout::kScanNet ? "scannet" : "7scenes"},
      {"options", options.to_json()},
      {"segmentation", a.segmentation},
      {"frame_step", a.frame_step},
      {"threads", a.threads},
      {"frames", {{"in_sequence", seq.size()}, {"selected", indices.size()}, {"integrated", integrated},
                  {"skipped_pose", skipped_pose}, {"skipped_bad_input", skipped_bad}}},
      {"segmentation_warnings", warnings},
      {"map", {{"observed_voxels", mapper.observed_voxel_count()}, {"leaves", mapper.leaf_count()},
               {"memory_bytes", mapper.memory_bytes()}, {"core_memory_bytes", mapper.core_memory_bytes()},
               {"core_bytes_per_allocated_voxel",
                static_cast<double>(mapper.core_memory_bytes()) / std::max<std::size_t>(1, mapper.leaf_count() * 512)},
               {"instances", mapper.instances().size()}}},
      {"mesh", {{"vertices", mesh.vertices.size()}, {"faces", mesh.faces.size()}}},
      {"timings_ms_per_frame", {{"read", read_ms * k}, {"preprocess", sum.preprocess_ms * k},
                                {"band", sum.band_ms * k}, {"integrate", sum.integrate_ms * k},
                                {"associate", sum.associate_ms * k}, {"vote", sum.vote_ms * k}}},
      {"mesh_ms", mesh_ms},
      {"frames_per_second", integrated / loop_s},
      {"total_seconds", seconds_since(t_start)},
      {"per_frame", per_frame}};
  write_text_atomically(out / "report.json", report.dump(1) + "\n");
  std::printf("%d frames integrated (%d skipped) in %.1f s, %.1f frames/s; %zu voxels, %zu instances -> %s\n",
              integrated, skipped_pose + skipped_bad, loop_s, integrated / loop_s,
              mapper.observed_voxel_count(), mapper.instances().size(), out.string().c_str());
}

}  // namespace

void add_reconstruct_command(CLI::App& app) {
  auto args = std::make_shared<ReconstructArgs>();
  CLI::App* cmd = app.add_subcommand("reconstruct", "Integrate a posed RGB-D sequence into a panoptic map");
  cmd->add_option("--sequence", args->sequence, "Sequence directory (ScanNet export or 7-Scenes layout)")->required();
  cmd->add_option("--out", args->out, "Output directory for map.vdb, mesh.ply, report.json")->required();
  args->mapper.add_to(*cmd);
  cmd->add_option("--frame-step", args->frame_step, "Process every k-th frame");
  cmd->add_option("--max-frames", args->max_frames, "Stop after this many frames (0 = all)");
  cmd->add_option("--threads", args->threads, "Worker threads (0 = all cores)");
  cmd->add_flag("--skip-bad-frames", args->skip_bad_frames, "Warn and skip unreadable frames instead of failing");
  cmd->add_option("--segmentation", args->segmentation, "none | panoptic | scannet-gt");
  cmd->add_option("--segmentation-dir", args->segmentation_dir, "COCO panoptic directory (default SEQUENCE/panoptic)");
  cmd->add_option("--categories", args->categories, "Categories JSON (default SEQUENCE/panoptic_categories.json; scannet-gt: the 20 ScanNet classes)");
  cmd->add_option("--label-map", args->label_map, "ScanNet label table TSV (v1 or v2) for scannet-gt");
  cmd->add_option("--color", args->mesh_color, "Mesh vertex colours: rgb | semantic | instance");
  cmd->callback([args] { run(*args); });
}

}  // namespace pvdb::apps
