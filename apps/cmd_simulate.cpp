// `panopticvdb simulate`: a generated (or ScanNet-mesh-based) panoptic RGB-D sequence with
// exact ground truth, in ScanNet's export layout (simulation/simulate.h).
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/cli_checks.h"
#include "apps/commands.h"
#include "io/error.h"
#include "io/label_table.h"
#include "io/scannet_gt.h"
#include "simulation/procedural.h"
#include "simulation/simulate.h"
#include "simulation/simulate_lidar.h"

namespace pvdb::apps {

namespace {
struct SimulateArgs {
  sim::SimulationOptions options;
  std::string sensor = "rgbd";
  std::string size;  // default room (rgbd) or street (lidar)
  sim::LidarSimulationOptions lidar;
  std::string name;
  bool no_noise = false;
  std::string mesh_gt, scene, label_map;
  std::string error_kinds;
  std::vector<double> second_sensor;  // x y z roll pitch yaw
};
}  // namespace

void add_simulate_command(CLI::App& app) {
  auto args = std::make_shared<SimulateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "simulate",
      "Generate a panoptic RGB-D sequence (ScanNet layout) or a LiDAR drive (SemanticKITTI "
      "layout) with exact ground truth");
  cmd->add_option("--out", args->options.out, "Output directory")->required();
  cmd->add_option("--sensor", args->sensor,
                  "rgbd (a hand-held RGB-D camera indoors) or lidar (a 64-beam spinning LiDAR on "
                  "a car driving procedural streets)")
      ->check(CLI::IsMember({"rgbd", "lidar"}))
      ->capture_default_str();
  cmd->add_option("--seed", args->options.seed, "Random seed (scene, camera path, noise, errors)");
  cmd->add_option("--size", args->size,
                  "Procedural scene size: room | apartment | floor (rgbd, default room), "
                  "street | town (lidar, default street)");
  auto* frames = cmd->add_option("--frames", args->options.frames, "Number of frames (rgbd)");
  auto* width = cmd->add_option("--width", args->options.width, "Image width in pixels (rgbd)");
  auto* height = cmd->add_option("--height", args->options.height, "Image height in pixels (rgbd)");
  auto* scans = cmd->add_option("--scans", args->lidar.scans,
                                "Number of LiDAR scans, one per 0.1 s at 10 m/s (lidar; default "
                                "0 = the whole route)");
  auto* blocks = cmd->add_option("--blocks", args->lidar.town_blocks,
                                 "Town of N x N blocks of 90 m (lidar, --size town; default 3: a "
                                 "1.33 km route; 6: 4.28 km)");
  auto* steps = cmd->add_option("--azimuth-steps", args->lidar.azimuth_steps,
                                "Azimuth steps per LiDAR turn (lidar; default 2000)");
  auto* spacing = cmd->add_option("--gt-spacing", args->lidar.gt_spacing,
                                  "Spacing of the GT points in gt_points.ply, metres (lidar; "
                                  "default 0.05 street, 0.10 town)");
  auto* gt_range = cmd->add_option("--gt-max-range", args->lidar.gt_max_range,
                                   "GT points are the hits within this range of the sensor "
                                   "(lidar; default 70 m, reconstruct's KITTI default)");
  auto* second = cmd->add_option("--second-sensor", args->second_sensor,
                                 "A second LiDAR on the rig at X,Y,Z,ROLL,PITCH,YAW (metres, "
                                 "degrees; R = Rz Ry Rx) in the first sensor's frame, written to "
                                 "OUT/sensor1/ (lidar)")
                     ->delimiter(',')
                     ->expected(6);
  cmd->add_flag("--no-noise", args->no_noise, "Exact depth (no sensor noise model)");
  cmd->add_option("--seg-errors", args->options.segmentation_errors,
                  "Strength of the predicted-segmentation error model (0 = exact labels)");
  cmd->add_option("--seg-error-episodes", args->options.error_episode_frames,
                  "Coherent error model: each object's errors persist for episodes of this many "
                  "frames, masks may bleed (0 = errors independent per frame)")
      ->check(non_negative_number());
  cmd->add_flag("--seg-detector-errors", args->options.detector_errors,
                "Add a detector's errors: void clutter detected as things, truncated masks, "
                "shifted borders between touching objects");
  cmd->add_option("--seg-missed-stuff", args->options.missed_stuff,
                  "Share of missed things whose pixels take the stuff class around them, as a "
                  "panoptic head fills unclaimed pixels (else they stay void)")
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--seg-error-kinds", args->error_kinds,
                  "Only these kinds of segmentation error, comma-separated: merge, miss, class, "
                  "split, boundary, bleed (coherent model), clutter, truncate, border (detector); "
                  "default all");
  cmd->add_option("--name", args->name,
                  "Scene name of the ground-truth files (default sim_SIZE_SEED, or --scene)");
  cmd->add_option(
      "--mesh-gt", args->mesh_gt,
      "Render a labelled ScanNet GT mesh from this folder instead of a procedural scene");
  cmd->add_option("--scene", args->scene, "ScanNet scene name for --mesh-gt (e.g. scene0000_00)");
  cmd->add_option("--label-map", args->label_map,
                  "ScanNet label table (v1 or v2 TSV) for --mesh-gt");
  cmd->callback([args, frames, width, height, scans, blocks, steps, spacing, gt_range, second,
                 cmd]() {
    if (args->sensor == "lidar") {
      for (const CLI::Option* rgbd_only : {frames, width, height})
        if (rgbd_only->count() > 0)
          throw InputError(rgbd_only->get_name(), "applies to --sensor rgbd only");
      for (const char* rgbd_only :
           {"--mesh-gt", "--scene", "--label-map", "--name", "--seg-detector-errors",
            "--seg-error-kinds", "--seg-missed-stuff"})
        if (cmd->get_option(rgbd_only)->count() > 0)
          throw InputError(rgbd_only, "applies to --sensor rgbd only");
      sim::LidarSimulationOptions o = args->lidar;
      o.out = args->options.out;
      o.seed = args->options.seed;
      o.noise = !args->no_noise;
      o.segmentation_errors = args->options.segmentation_errors;
      o.size = sim::parse_street_size(args->size.empty() ? "street" : args->size);
      if (blocks->count() > 0 && o.size != sim::StreetSize::kTown)
        throw InputError("--blocks", "applies to --size town only");
      if (second->count() > 0) {
        const std::vector<double>& e = args->second_sensor;
        o.second_sensor = true;
        o.second_to_first = sim::extrinsics_from(e[0], e[1], e[2], e[3], e[4], e[5]);
      }
      const sim::LidarSimulationSummary s = sim::simulate_lidar(o);
      std::cout << "simulated " << s.scans << " LiDAR scans (" << s.points << " points) of a "
                << (args->size.empty() ? "street" : args->size) << " drive of " << s.driven
                << " m (route " << s.route_length << " m; " << s.things << " things, "
                << s.objects - s.things << " stuff classes; " << s.gt_points << " GT points) in "
                << s.seconds << " s (ray casting " << s.raycast_seconds
                << " s summed over scans) -> " << o.out.string()
                << (o.second_sensor ? " (second sensor: sensor1/)" : "") << "\n";
      return;
    }
    for (const CLI::Option* lidar_only : {scans, blocks, steps, spacing, gt_range, second})
      if (lidar_only->count() > 0)
        throw InputError(lidar_only->get_name(), "applies to --sensor lidar only");
    if (args->size.empty()) args->size = "room";
    sim::SimulationOptions options = args->options;
    options.noise = !args->no_noise;
    if (!args->error_kinds.empty()) {
      try {
        options.error_kinds = sim::parse_error_kinds(args->error_kinds);
      } catch (const std::invalid_argument& e) {
        throw InputError("--seg-error-kinds", e.what());
      }
      if ((options.error_kinds & sim::kBleedErrors) && options.error_kinds != sim::kAllErrors &&
          options.error_episode_frames == 0)
        throw InputError("--seg-error-kinds",
                         "bleed needs the coherent model (--seg-error-episodes)");
      const unsigned detector = sim::kClutterErrors | sim::kTruncateErrors | sim::kBorderErrors;
      if ((options.error_kinds & detector) && options.error_kinds != sim::kAllErrors &&
          !options.detector_errors)
        throw InputError("--seg-error-kinds",
                         "clutter, truncate and border need --seg-detector-errors");
    }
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
