// panopticvdb mesh MAP OUT.ply: re-export the mesh (with instance labels) of a saved map.
// panopticvdb info MAP: grids, voxel counts, bounding box, memory and metadata of a saved map.
#include <cstdio>
#include <iostream>

#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "engine/mapper.h"
#include "grids/map_file.h"
#include "io/ply.h"

namespace pvdb::apps {

void add_mesh_command(CLI::App& app) {
  struct Args {
    std::string map, out, color = "rgb";
  };
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand("mesh", "Extract the labelled mesh of a saved map");
  cmd->add_option("map", a->map, "map.vdb")->required();
  cmd->add_option("out", a->out, "output .ply")->required();
  cmd->add_option("--color", a->color, "rgb | semantic | instance");
  cmd->callback([a] {
    const MeshColor color = parse_mesh_color(a->color);
    const Mapper mapper = Mapper::load(a->map);
    const Mesh mesh = mapper.mesh(color);
    write_ply(a->out, mesh);
    std::printf("%zu vertices, %zu faces -> %s\n", mesh.vertices.size(), mesh.faces.size(), a->out.c_str());
  });
}

void add_info_command(CLI::App& app) {
  auto path = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand("info", "Describe a saved map");
  cmd->add_option("map", *path, "map.vdb")->required();
  cmd->callback([path] {
    const MapFile map = load_map(*path);
    const MapGrids& g = map.grids;
    nlohmann::json grids = nlohmann::json::array();
    std::vector<openvdb::GridBase::Ptr> all{g.tsdf, g.weight, g.instance, g.instance_weight};
    if (g.color) all.push_back(g.color);
    for (const auto& grid : all) {
      const openvdb::CoordBBox box = grid->evalActiveVoxelBoundingBox();
      const openvdb::Vec3d lo = grid->indexToWorld(box.min()), hi = grid->indexToWorld(box.max());
      grids.push_back({{"name", grid->getName()}, {"type", grid->valueType()},
                       {"active_voxels", grid->activeVoxelCount()}, {"memory_bytes", grid->memUsage()},
                       {"bbox_min_m", {lo.x(), lo.y(), lo.z()}}, {"bbox_max_m", {hi.x(), hi.y(), hi.z()}}});
    }
    const nlohmann::json instances = nlohmann::json::parse(map.instances_json, nullptr, false);
    nlohmann::json info = {
        {"file", *path},
        {"voxel_size", g.settings.voxel_size},
        {"truncation", g.settings.truncation},
        {"format_version", kMapFormatVersion},
        {"leaves", g.leaf_count()},
        {"observed_voxels", g.observed_voxel_count()},
        {"memory_bytes", g.memory_bytes()},
        {"grids", grids},
        {"instances", instances.is_object() && instances.contains("instances") ? instances["instances"].size() : 0},
        {"options", nlohmann::json::parse(map.options_json, nullptr, false)}};
    std::cout << info.dump(2) << "\n";
  });
}

}  // namespace pvdb::apps
