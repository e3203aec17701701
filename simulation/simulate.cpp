#include "simulation/simulate.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <set>

#include "io/error.h"
#include "simulation/camera_path.h"
#include "simulation/depth_noise.h"
#include "simulation/random.h"
#include "simulation/rasterizer.h"
#include "simulation/scannet_export.h"
#include "simulation/segmentation_errors.h"

namespace pvdb::sim {

namespace fs = std::filesystem;

namespace {

enum Purpose : std::uint64_t { kDepthNoise = 3, kSegmentation = 4 };

void validate(const SimulationOptions& o) {
  if (o.frames < 1) throw InputError("--frames", "must be at least 1");
  if (o.width < 8 || o.height < 8 || o.width > 4096 || o.height > 4096) {
    throw InputError("--width/--height", "image size must be within 8..4096 pixels");
  }
  if (!(o.segmentation_errors >= 0 && o.segmentation_errors <= 10)) {
    throw InputError("--seg-errors", "strength must be within 0..10");
  }
}

void make_dirs(const fs::path& out) {
  for (const char* sub :
       {"color", "depth", "pose", "intrinsic", "label-filt", "instance-filt", "panoptic"}) {
    std::error_code ec;
    fs::create_directories(out / sub, ec);
    if (ec || !fs::is_directory(out / sub)) {
      throw InputError(out.string(), "cannot create output directory (" +
                                         (ec ? ec.message() : std::string("not a directory")) +
                                         ")");
    }
  }
}

}  // namespace

SimulationSummary simulate(const Scene& scene, const SimulationOptions& o) {
  validate(o);
  const auto start = std::chrono::steady_clock::now();
  make_dirs(o.out);

  // ScanNet's depth camera, scaled to the image size; depth and colour share it.
  const double f = 571.623718 * o.width / 640.0;
  const Intrinsics k{f, f, (o.width - 1) / 2.0, (o.height - 1) / 2.0, o.width, o.height};
  Eigen::Matrix4d km = Eigen::Matrix4d::Identity();
  km(0, 0) = k.fx, km(1, 1) = k.fy, km(0, 2) = k.cx, km(1, 2) = k.cy;
  write_matrix(o.out / "intrinsic" / "intrinsic_depth.txt", km);
  write_matrix(o.out / "intrinsic" / "intrinsic_color.txt", km);
  write_matrix(o.out / "intrinsic" / "extrinsic_depth.txt", Eigen::Matrix4d::Identity());
  write_matrix(o.out / "intrinsic" / "extrinsic_color.txt", Eigen::Matrix4d::Identity());
  const CategorySet categories = CategorySet::scannet20();
  write_categories_json(o.out / "panoptic_categories.json", categories);

  CameraPathOptions path_options;
  path_options.frames = o.frames;
  path_options.seed = o.seed;
  const std::vector<Eigen::Matrix4d> poses = generate_camera_path(scene, path_options);

  const int objects = static_cast<int>(scene.objects.size());
  std::vector<int> object_category(objects), object_raw(objects, 0);
  for (int i = 0; i < objects; ++i) {
    object_category[i] = scene.objects[i].category;
    for (const RawCategory& row : scene.label_table) {
      if (row.name == scene.objects[i].raw_category) object_raw[i] = row.id;
    }
  }
  const bool wide_instances = objects > 254;
  const DepthNoise noise;
  const Eigen::Vector3d light(0.3, 0.2, 1.0);
  std::unique_ptr<std::atomic<std::uint8_t>[]> seen(
      new std::atomic<std::uint8_t>[scene.faces.size()]());

  tbb::parallel_for(
      tbb::blocked_range<int>(0, o.frames, 1), [&](const tbb::blocked_range<int>& range) {
        for (int i = range.begin(); i != range.end(); ++i) {
          Camera camera;
          camera.intrinsics = k;
          camera.camera_to_world = poses[i];
          const RenderBuffers buffers = render_scene(scene, camera);
          const cv::Mat color =
              shade(scene.vertices, scene.colors, scene.faces, camera, buffers, light, {0, 0, 0});
          Rng noise_rng(stream_seed(o.seed, kDepthNoise, i));
          const cv::Mat depth = sense_depth(buffers.depth, o.noise ? &noise : nullptr, noise_rng);

          cv::Mat object_map(o.height, o.width, CV_32S), label(o.height, o.width, CV_16U);
          cv::Mat instance(o.height, o.width, wide_instances ? CV_16U : CV_8U);
          for (int v = 0; v < o.height; ++v) {
            const std::int32_t* face = buffers.face.ptr<std::int32_t>(v);
            std::int32_t* obj = object_map.ptr<std::int32_t>(v);
            std::uint16_t* lab = label.ptr<std::uint16_t>(v);
            for (int u = 0; u < o.width; ++u) {
              const int object = face[u] >= 0 ? scene.face_object[face[u]] : -1;
              if (face[u] >= 0) seen[face[u]].store(1, std::memory_order_relaxed);
              const bool labelled = object >= 0 && object_category[object] > 0;
              obj[u] = object;
              lab[u] = static_cast<std::uint16_t>(labelled ? object_raw[object] : 0);
              const int inst = labelled ? object + 1 : 0;
              if (wide_instances) {
                instance.ptr<std::uint16_t>(v)[u] = static_cast<std::uint16_t>(inst);
              } else {
                instance.ptr<std::uint8_t>(v)[u] = static_cast<std::uint8_t>(inst);
              }
            }
          }
          Rng segmentation_rng(stream_seed(o.seed, kSegmentation, i));
          const PanopticImage panoptic = predict_panoptic(
              object_map, object_category, categories, o.segmentation_errors, segmentation_rng,
              {o.error_episode_frames, o.seed, i, o.detector_errors, o.error_kinds,
               o.missed_stuff});

          const std::string n = std::to_string(i);
          write_jpg(o.out / "color" / (n + ".jpg"), color);
          write_png(o.out / "depth" / (n + ".png"), depth);
          write_matrix(o.out / "pose" / (n + ".txt"), poses[i]);
          write_png(o.out / "label-filt" / (n + ".png"), label);
          write_png(o.out / "instance-filt" / (n + ".png"), instance);
          write_panoptic(o.out / "panoptic" / (n + ".png"), o.out / "panoptic" / (n + ".json"),
                         panoptic);
        }
      });

  // Ground truth: the observed faces and their vertices.
  SimulationSummary summary;
  std::vector<std::int32_t> remap(scene.vertices.size(), -1);
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Rgb> colors;
  std::vector<std::int32_t> segment_of_vertex;
  std::vector<std::array<std::int32_t, 3>> faces;
  std::vector<std::set<int>> segments_of_object(objects);
  // Coincident vertices (the seams where separately built parts meet) are welded into the first
  // one, as in ScanNet's meshes: one position, one vertex, one label.
  std::map<std::array<float, 3>, std::int32_t> vertex_at;
  for (std::size_t fi = 0; fi < scene.faces.size(); ++fi) {
    if (!seen[fi].load(std::memory_order_relaxed)) continue;
    std::array<std::int32_t, 3> face;
    for (int c = 0; c < 3; ++c) {
      const int v = scene.faces[fi][c];
      if (remap[v] < 0) {
        const Eigen::Vector3f& p = scene.vertices[v];
        const auto [at, inserted] =
            vertex_at.emplace(std::array<float, 3>{p.x(), p.y(), p.z()}, static_cast<std::int32_t>(vertices.size()));
        remap[v] = at->second;
        if (!inserted) {
          face[c] = remap[v];
          continue;
        }
        vertices.push_back(scene.vertices[v]);
        colors.push_back(scene.colors[v]);
        segment_of_vertex.push_back(scene.vertex_segment[v]);
        segments_of_object[scene.vertex_object[v]].insert(scene.vertex_segment[v]);
      }
      face[c] = remap[v];
    }
    if (face[0] != face[1] && face[1] != face[2] && face[0] != face[2]) faces.push_back(face);
  }
  std::vector<SegGroup> groups;
  std::map<std::string, int> count_by_raw;
  for (int i = 0; i < objects; ++i) {
    if (scene.objects[i].category <= 0) continue;
    ++count_by_raw[scene.objects[i].raw_category];
    if (segments_of_object[i].empty()) continue;
    groups.push_back({i,
                      scene.objects[i].raw_category,
                      {segments_of_object[i].begin(), segments_of_object[i].end()}});
  }
  std::vector<int> counts;
  for (const RawCategory& row : scene.label_table) counts.push_back(count_by_raw[row.name]);
  write_scannet_mesh(o.out / (scene.name + "_vh_clean_2.ply"), vertices, colors, faces);
  write_segments_json(o.out / (scene.name + "_vh_clean_2.0.010000.segs.json"), scene.name,
                      segment_of_vertex);
  write_aggregation_json(o.out / (scene.name + ".aggregation.json"), scene.name, groups);
  write_label_table(o.out / "labels.combined.tsv", scene.label_table, counts, categories);

  summary.frames = o.frames;
  summary.objects =
      static_cast<std::size_t>(std::count_if(scene.objects.begin(), scene.objects.end(),
                                             [](const SceneObject& s) { return s.category > 0; }));
  summary.scene_vertices = scene.vertices.size();
  summary.scene_faces = scene.faces.size();
  summary.gt_vertices = vertices.size();
  summary.gt_faces = faces.size();
  summary.gt_objects = groups.size();
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

Scene scene_from_scannet(const ScanNetScene& gt) {
  const Mesh& mesh = gt.mesh;
  Scene scene;
  scene.name = gt.name;
  const CategorySet categories = CategorySet::scannet20();
  for (const Category& c : categories.all()) scene.label_table.push_back({c.id, c.name, c.id});
  const std::size_t n = mesh.vertices.size();
  if (n == 0 || mesh.faces.empty()) throw InputError(gt.name, "the ground-truth mesh has no faces");
  // Objects: one per instance id in increasing order, then one void object.
  std::map<int, int> object_of_instance;
  for (std::size_t v = 0; v < n; ++v) {
    const int inst = mesh.instances.empty() ? 0 : mesh.instances[v];
    const int label = mesh.labels.empty() ? 0 : mesh.labels[v];
    if (inst > 0 && label > 0) object_of_instance.emplace(inst, label);
  }
  for (auto& [inst, index] : object_of_instance) {
    const int label = index;
    SceneObject object;
    object.category = label;
    object.raw_category = categories.find(label) ? categories.find(label)->name : std::string();
    index = static_cast<int>(scene.objects.size());
    scene.objects.push_back(object);
  }
  const int void_object = static_cast<int>(scene.objects.size());
  scene.objects.push_back(SceneObject{});
  scene.vertices = mesh.vertices;
  scene.colors.resize(n, {128, 128, 128});
  if (mesh.colors.size() == n)
    std::copy(mesh.colors.begin(), mesh.colors.end(), scene.colors.begin());
  std::vector<float> floor_heights, heights;
  for (std::size_t v = 0; v < n; ++v) {
    const int inst = mesh.instances.empty() ? 0 : mesh.instances[v];
    const int label = mesh.labels.empty() ? 0 : mesh.labels[v];
    const auto it = object_of_instance.find(inst);
    const int object =
        inst > 0 && label > 0 && it != object_of_instance.end() ? it->second : void_object;
    scene.vertex_object.push_back(object);
    scene.vertex_segment.push_back(object);
    scene.objects[object].bounds.extend(mesh.vertices[v].cast<double>());
    heights.push_back(mesh.vertices[v].z());
    if (label == 2) floor_heights.push_back(mesh.vertices[v].z());
  }
  scene.segment_count = static_cast<int>(scene.objects.size());
  std::vector<float>& h = floor_heights.size() >= 100 ? floor_heights : heights;
  std::nth_element(h.begin(), h.begin() + h.size() / 50, h.end());
  scene.floor_z = h[h.size() / 50];
  // Chunks: faces binned by the 1 m cell of their first vertex.
  std::vector<std::pair<std::array<int, 3>, int>> keyed;
  for (std::size_t fi = 0; fi < mesh.faces.size(); ++fi) {
    const Eigen::Vector3f& p = mesh.vertices[mesh.faces[fi][0]];
    keyed.push_back({{static_cast<int>(std::floor(p.x())), static_cast<int>(std::floor(p.y())),
                      static_cast<int>(std::floor(p.z()))},
                     static_cast<int>(fi)});
  }
  std::stable_sort(keyed.begin(), keyed.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  for (std::size_t i = 0; i < keyed.size(); ++i) {
    const auto& face = mesh.faces[keyed[i].second];
    if (i == 0 || keyed[i].first != keyed[i - 1].first) {
      scene.chunks.push_back({static_cast<int>(scene.faces.size()), 0, {}});
    }
    scene.faces.push_back(face);
    scene.face_object.push_back(scene.vertex_object[face[0]]);
    SceneChunk& chunk = scene.chunks.back();
    ++chunk.face_count;
    for (int c = 0; c < 3; ++c) chunk.bounds.extend(mesh.vertices[face[c]]);
  }
  return scene;
}

}  // namespace pvdb::sim
