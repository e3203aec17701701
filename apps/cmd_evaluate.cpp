// `panopticvdb evaluate`: 3D panoptic quality of a reconstruction on ScanNet ground truth.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "apps/cli_checks.h"
#include "apps/commands.h"
#include "evaluation/panoptic_quality.h"
#include "evaluation/prediction.h"
#include "evaluation/report.h"
#include "evaluation/transfer.h"
#include "io/atomic_file.h"
#include "io/categories.h"
#include "io/error.h"
#include "io/label_table.h"
#include "io/ply.h"
#include "io/scannet_gt.h"
#include "io/semantic_kitti.h"

namespace pvdb::apps {

namespace {
struct EvaluateOptions {
  std::string gt_dir;
  std::string scene;
  std::string scenes;
  std::string label_map;
  std::string prediction;
  std::string protocol = "default";
  double max_distance = 0.0;  // 0: the protocol's own (default 0.10 m, tut none)
  std::string json;
  std::string colored_gt;
  std::string export_gt;
  std::string gt_points;   // labelled point GT instead of a ScanNet scene
  std::string categories;  // of --gt-points (default SemanticKITTI's 19 classes)
};

std::string trim(const std::string& s) {
  const auto first = s.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return "";
  return s.substr(first, s.find_last_not_of(" \t\r\n") - first + 1);
}

// --scene NAME, or --scenes as a file of names (one a line, '#' comments) or a,b,c.
std::vector<std::string> scene_names(const EvaluateOptions& o) {
  if (!o.scene.empty()) return {o.scene};
  std::vector<std::string> names;
  if (std::filesystem::is_regular_file(o.scenes)) {
    std::ifstream in(o.scenes);
    if (!in) throw InputError(o.scenes, "cannot open scene list");
    for (std::string line; std::getline(in, line);) {
      line = trim(line);
      if (!line.empty() && line[0] != '#') names.push_back(line);
    }
  } else {
    std::size_t start = 0;
    for (;;) {
      const std::size_t comma = o.scenes.find(',', start);
      const std::string name = trim(o.scenes.substr(start, comma - start));
      if (!name.empty()) names.push_back(name);
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
  }
  if (names.empty()) throw InputError("--scenes", "no scene names in '" + o.scenes + "'");
  return names;
}

// `pattern` with every "{scene}" replaced by `scene`; several scenes need the placeholder.
std::filesystem::path per_scene(const std::string& option, const std::string& pattern,
                                const std::string& scene, std::size_t scene_count) {
  const std::string placeholder = "{scene}";
  if (scene_count > 1 && pattern.find(placeholder) == std::string::npos) {
    throw InputError(option, "needs a {scene} placeholder when several scenes are evaluated");
  }
  std::string path = pattern;
  for (std::size_t at; (at = path.find(placeholder)) != std::string::npos;) {
    path.replace(at, placeholder.size(), scene);
  }
  return path;
}

// "0.10 m" for two-decimal limits, every digit otherwise (0.005 must not read "0.00 m").
std::string metres_text(double metres) {
  char text[32];
  std::snprintf(text, sizeof text, "%.2f m", metres);
  if (std::stod(text) != metres) std::snprintf(text, sizeof text, "%g m", metres);
  return text;
}

void write_report(const EvaluateOptions& o, const evaluation::PanopticSummary& summary,
                  const std::vector<std::string>& scenes, double max_distance) {
  if (o.json.empty()) return;
  nlohmann::json report = evaluation::report_json(summary, scenes);
  report["max_distance"] =
      std::isfinite(max_distance) ? nlohmann::json(max_distance) : nlohmann::json(nullptr);
  write_text_atomically(o.json, report.dump(2) + "\n");
}

// --gt-points: PQ on labelled GT points (x y z label instance), the map's surface labels moved
// onto them; class 0 (and any id outside the category set) is void, things under 50 points and
// stuff of any size count, as semantic-kitti-api scores panoptic LiDAR segmentation.
void run_point_evaluate(const EvaluateOptions& o) {
  if (o.prediction.empty())
    throw InputError("evaluate", "--prediction is required with --gt-points");
  const CategorySet categories =
      o.categories.empty() ? semantic_kitti_categories() : CategorySet::read_json(o.categories);
  const evaluation::LabelledPoints gt = evaluation::read_labelled_ply(o.gt_points);
  const evaluation::LabelledPoints prediction = evaluation::read_prediction(o.prediction);
  const double max_distance =
      evaluation::transfer_limit(evaluation::Protocol::kDefault, o.max_distance);
  const evaluation::Transfer transfer =
      evaluation::transfer_labels(prediction, gt.positions, static_cast<float>(max_distance));
  const evaluation::PanopticCounts counts =
      evaluation::count_matches({gt.instances, gt.labels}, transfer.labels, categories,
                                evaluation::Protocol::kDefault, evaluation::kPointSegmentMinimum);
  const evaluation::PanopticSummary summary =
      evaluation::summarize(counts, categories, evaluation::Protocol::kDefault);
  const std::string limit_text = metres_text(max_distance);
  std::cerr << o.gt_points << ": " << gt.positions.size() << " GT points, "
            << prediction.positions.size() << " predicted points, " << transfer.beyond_max_distance
            << " GT points beyond the distance limit (" << limit_text << ")\n";
  std::cout << "Panoptic quality (points: things of 50+ points, distance limit " << limit_text
            << ", percent)\n\n"
            << evaluation::report_markdown(summary);
  write_report(o, summary, {std::filesystem::path(o.gt_points).filename().string()}, max_distance);
}

void run_evaluate(const EvaluateOptions& o) {
  if (!o.gt_points.empty()) return run_point_evaluate(o);
  if (!std::filesystem::is_directory(o.gt_dir)) {
    throw MissingInputError(o.gt_dir, "ground-truth directory not found");
  }
  if (o.prediction.empty() && o.export_gt.empty()) {
    throw InputError("evaluate", "--prediction is required (unless only --export-gt is wanted)");
  }
  const std::vector<std::string> scenes = scene_names(o);
  const LabelTable table = read_label_table(o.label_map);
  const CategorySet categories = CategorySet::scannet20();
  const auto protocol =
      o.protocol == "tut" ? evaluation::Protocol::kTut : evaluation::Protocol::kDefault;

  // The paper's evaluator transfers labels with no distance limit; ours cuts at 0.10 m.
  const double max_distance = evaluation::transfer_limit(protocol, o.max_distance);
  const std::string limit_text =
      std::isfinite(max_distance) ? metres_text(max_distance) : "none (tut protocol, as the paper)";

  evaluation::PanopticCounts total;
  for (const std::string& scene : scenes) {
    const ScanNetScene gt = read_scannet_gt(o.gt_dir, scene, table);
    if (!o.export_gt.empty()) {
      write_ply(per_scene("--export-gt", o.export_gt, scene, scenes.size()), gt.mesh);
    }
    if (o.prediction.empty()) continue;
    const evaluation::LabelledPoints prediction =
        evaluation::read_prediction(per_scene("--prediction", o.prediction, scene, scenes.size()));
    const evaluation::Transfer transfer =
        evaluation::transfer_labels(prediction, gt.mesh.vertices, static_cast<float>(max_distance));
    if (!o.colored_gt.empty()) {
      write_ply(per_scene("--colored-gt", o.colored_gt, scene, scenes.size()),
                evaluation::colored_by_labels(gt.mesh, transfer.labels));
    }
    evaluation::accumulate(total, evaluation::count_matches({gt.mesh.instances, gt.mesh.labels},
                                                            transfer.labels, categories, protocol));
    std::cerr << scene << ": " << gt.mesh.vertices.size() << " GT vertices, "
              << prediction.positions.size() << " predicted points, "
              << transfer.beyond_max_distance << " GT vertices beyond the distance limit ("
              << limit_text << ")\n";
  }
  if (o.prediction.empty()) return;

  const evaluation::PanopticSummary summary = evaluation::summarize(total, categories, protocol);
  std::cout << "Panoptic quality (" << o.protocol << " protocol, " << scenes.size()
            << (scenes.size() == 1 ? " scene" : " scenes") << ", distance limit " << limit_text
            << ", percent)\n\n"
            << evaluation::report_markdown(summary);
  write_report(o, summary, scenes, max_distance);
}
}  // namespace

void add_evaluate_command(CLI::App& app) {
  auto options = std::make_shared<EvaluateOptions>();
  CLI::App* cmd = app.add_subcommand("evaluate",
                                     "3D panoptic quality of a reconstruction on ScanNet "
                                     "ground-truth vertices or labelled GT points");
  auto* gt = cmd->add_option("--gt", options->gt_dir,
                             "ScanNet scans folder (holding SCENE/ or the scene files directly)");
  auto* gt_points = cmd->add_option(
      "--gt-points", options->gt_points,
      "labelled GT points instead: a PLY with vertex x y z, label (category id, 0 = void) and "
      "instance (e.g. the simulator's or a SemanticKITTI accumulation)");
  cmd->add_option("--categories", options->categories,
                  "with --gt-points: COCO-style categories JSON (default: SemanticKITTI's 19 train "
                  "classes)")
      ->needs(gt_points);
  gt->excludes(gt_points);
  auto* scene = cmd->add_option("--scene", options->scene, "scene name, e.g. scene0000_00");
  auto* scenes = cmd->add_option("--scenes", options->scenes,
                                 "several scenes: a,b,c or a file with one name a line "
                                 "(counts pooled per class)");
  scene->excludes(scenes);
  scenes->excludes(scene);
  auto* label_map = cmd->add_option("--label-map", options->label_map,
                                    "ScanNet label table (scannetv2-labels.combined.tsv or v1 "
                                    "scannet-labels.combined.tsv)");
  for (auto* scannet_only : {scene, scenes, label_map}) scannet_only->excludes(gt_points);
  cmd->add_option("--prediction", options->prediction,
                  "reconstructed mesh PLY with vertex instance and label, or a map .vdb ({scene} is replaced "
                  "by the scene name)");
  cmd->add_option("--protocol", options->protocol,
                  "default (panopticapi rules on vertices) or tut (the paper's evaluator)")
      ->check(CLI::IsMember({"default", "tut"}))
      ->capture_default_str();
  cmd->add_option("--max-distance", options->max_distance,
                  "GT vertices farther than this from the prediction stay unlabelled (metres; "
                  "default 0.10, and no limit under --protocol tut, as the paper's evaluator)")
      ->check(non_negative_number())
      ->capture_default_str();
  cmd->add_option("--json", options->json, "write the report as JSON here");
  cmd->add_option("--colored-gt", options->colored_gt,
                  "write the GT mesh coloured by the transferred prediction here (PLY, {scene})");
  cmd->add_option("--export-gt", options->export_gt,
                  "write the GT mesh with GT instance and label here (PLY, {scene})");
  cmd->callback([options]() {
    if (options->gt_points.empty()) {
      if (options->gt_dir.empty()) throw CLI::RequiredError("--gt (or --gt-points)");
      if (options->label_map.empty()) throw CLI::RequiredError("--label-map");
      if (options->scene.empty() && options->scenes.empty()) {
        throw CLI::RequiredError("--scene or --scenes");
      }
    }
    run_evaluate(*options);
  });
}

}  // namespace pvdb::apps
