// `panopticvdb simulate`: a generated (or ScanNet-mesh-based) panoptic RGB-D sequence with
// exact ground truth, in ScanNet's export layout (simulation/simulate.h).
#include <iostream>
#include <memory>
#include <string>

#include "apps/commands.h"
#include "io/error.h"
#include "io/label_table.h"
#include "io/scannet_gt.h"
#include "simulation/procedural.h"
#include "simulation/simulate.h"

namespace pvdb::apps {

namespace {
struct SimulateArgs {
  sim::SimulationOptions options;
  std::string size = "room";
  std::string name;
  bool no_noise = false;
  std::string mesh_gt, scene, label_map;
};
}  // namespace

void add_simulate_command(CLI::App& app) {
  auto args = std::make_shared<SimulateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "simulate", "Generate a panoptic RGB-D sequence with exact ground truth (ScanNet layout)");
  cmd->add_option("--out", args->options.out, "Output directory")->required();
  cmd->add_option("--seed", args->options.seed, "Random seed (scene, camera path, noise, errors)");
  cmd->add_option("--size", args->size, "Procedural scene size: room | apartment | floor");
  cmd->add_option("--frames", args->options.frames, "Number of frames");
  cmd->add_option("--width", args->options.width, "Image width in pixels");
  cmd->add_option("--height", args->options.height, "Image height in pixels");
  cmd->add_flag("--no-noise", args->no_noise, "Exact depth (no sensor noise model)");
  cmd->add_option("--seg-errors", args->options.segmentation_errors,
                  "Strength of the predicted-segmentation error model (0 = exact labels)");
  cmd->add_option("--seg-error-episodes", args->options.error_episode_frames,
                  "Coherent error model: each object's errors persist for episodes of this many "
                  "frames, masks may bleed (0 = errors independent per frame)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--name", args->name,
                  "Scene name of the ground-truth files (default sim_SIZE_SEED, or --scene)");
  cmd->add_option(
      "--mesh-gt", args->mesh_gt,
      "Render a labelled ScanNet GT mesh from this folder instead of a procedural scene");
  cmd->add_option("--scene", args->scene, "ScanNet scene name for --mesh-gt (e.g. scene0000_00)");
  cmd->add_option("--label-map", args->label_map,
                  "ScanNet label table (v1 or v2 TSV) for --mesh-gt");
  cmd->callback([args]() {
    sim::SimulationOptions options = args->options;
    options.noise = !args->no_noise;
    sim::Scene scene;
    if (!args->mesh_gt.empty()) {
      if (args->scene.empty()) throw InputError("--scene", "required with --mesh-gt");
      if (args->label_map.empty()) throw InputError("--label-map", "required with --mesh-gt");
      const LabelTable table = read_label_table(args->label_map);
      scene = sim::scene_from_scannet(read_scannet_gt(args->mesh_gt, args->scene, table));
      scene.name = args->name.empty() ? args->scene : args->name;
    } else {
      const sim::SceneSize size = sim::parse_scene_size(args->size);
      const std::string name = args->name.empty()
                                   ? "sim_" + args->size + "_" + std::to_string(options.seed)
                                   : args->name;
      scene = sim::generate_scene(options.seed, size, name);
    }
    const sim::SimulationSummary s = sim::simulate(scene, options);
    std::cout << "simulated " << s.frames << " frames of " << scene.name << " (" << s.objects
              << " objects; scene mesh " << s.scene_vertices << " vertices, observed ground truth "
              << s.gt_vertices << " vertices, " << s.gt_faces << " faces, " << s.gt_objects
              << " objects) in " << s.seconds << " s (" << s.frames / s.seconds << " frames/s) -> "
              << options.out.string() << "\n";
  });
}

}  // namespace pvdb::apps
