// `panopticvdb evaluate`: 3D panoptic quality of a reconstruction on ScanNet ground truth.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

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

void run_evaluate(const EvaluateOptions& o) {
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
  const bool limited = std::isfinite(max_distance);
  // "0.10 m" for two-decimal limits, every digit otherwise (0.005 must not read "0.00 m").
  char metres[32];
  std::snprintf(metres, sizeof metres, "%.2f m", max_distance);
  if (std::stod(metres) != max_distance) std::snprintf(metres, sizeof metres, "%g m", max_distance);
  const std::string limit_text = limited ? metres : "none (tut protocol, as the paper)";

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
  if (!o.json.empty()) {
    nlohmann::json report = evaluation::report_json(summary, scenes);
    report["max_distance"] = limited ? nlohmann::json(max_distance) : nlohmann::json(nullptr);
    write_text_atomically(o.json, report.dump(2) + "\n");
  }
}
}  // namespace

void add_evaluate_command(CLI::App& app) {
  auto options = std::make_shared<EvaluateOptions>();
  CLI::App* cmd = app.add_subcommand(
      "evaluate", "3D panoptic quality of a reconstructed mesh on ScanNet ground-truth vertices");
  cmd->add_option("--gt", options->gt_dir,
                  "ScanNet scans folder (holding SCENE/ or the scene files directly)")
      ->required();
  auto* scene = cmd->add_option("--scene", options->scene, "scene name, e.g. scene0000_00");
  auto* scenes = cmd->add_option("--scenes", options->scenes,
                                 "several scenes: a,b,c or a file with one name a line "
                                 "(counts pooled per class)");
  scene->excludes(scenes);
  scenes->excludes(scene);
  cmd->add_option("--label-map", options->label_map,
                  "ScanNet label table (scannetv2-labels.combined.tsv or v1 "
                  "scannet-labels.combined.tsv)")
      ->required();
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
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--json", options->json, "write the report as JSON here");
  cmd->add_option("--colored-gt", options->colored_gt,
                  "write the GT mesh coloured by the transferred prediction here (PLY, {scene})");
  cmd->add_option("--export-gt", options->export_gt,
                  "write the GT mesh with GT instance and label here (PLY, {scene})");
  cmd->callback([options]() {
    if (options->scene.empty() && options->scenes.empty()) {
      throw CLI::RequiredError("--scene or --scenes");
    }
    run_evaluate(*options);
  });
}

}  // namespace pvdb::apps
