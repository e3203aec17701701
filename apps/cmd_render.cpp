// panopticvdb render MESH.ply OUT.png: a PNG picture of a mesh with per-vertex colours (e.g. the
// panoptic mesh coloured by instance), seen from above one corner of its bounding box.
#include <cstdio>
#include <memory>
#include <string>

#include "apps/commands.h"
#include "io/error.h"
#include "io/ply.h"
#include "simulation/rasterizer.h"
#include "simulation/scannet_export.h"

namespace pvdb::apps {

void add_render_command(CLI::App& app) {
  struct Args {
    std::string mesh, out;
    int width = 1280, height = 960;
  };
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "render", "Render a PLY mesh with vertex colours to a PNG (overview from one upper corner)");
  cmd->add_option("mesh", a->mesh, "input .ply with red green blue vertex colours")->required();
  cmd->add_option("out", a->out, "output .png")->required();
  cmd->add_option("--width", a->width, "Image width in pixels")
      ->check(CLI::Range(16, 8192))
      ->capture_default_str();
  cmd->add_option("--height", a->height, "Image height in pixels")
      ->check(CLI::Range(16, 8192))
      ->capture_default_str();
  cmd->callback([a] {
    const Mesh mesh = read_ply(a->mesh);
    if (mesh.colors.size() != mesh.vertices.size()) {
      throw InputError(a->mesh, "no red green blue vertex colours to render");
    }
    if (mesh.faces.empty()) throw InputError(a->mesh, "no faces to render");
    const sim::Camera camera = sim::overview_camera(mesh, a->width, a->height);
    sim::write_png(a->out, sim::render_mesh_rgb(mesh, camera));
    std::printf("%zu faces rendered at %dx%d -> %s\n", mesh.faces.size(), a->width, a->height,
                a->out.c_str());
  });
}

}  // namespace pvdb::apps
