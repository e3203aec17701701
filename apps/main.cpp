// panopticvdb: online panoptic 3D reconstruction on OpenVDB. See README.md for the commands.
#include <malloc.h>

#include <exception>
#include <iostream>

#include "apps/commands.h"

int main(int argc, char** argv) {
  // Per-frame buffers of 0.1-30 MB (decoded images, band and label scratch) come from the heap and
  // are reused, instead of glibc's default of mmap and munmap per buffer above its adaptive
  // threshold, whose fresh pages fault on first touch every frame: 7-Scenes, 300 frames at 2 cm,
  // 56 k -> 15 k page faults and 2.03 -> 1.66 s. Free memory beyond 128 MB still goes back.
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 128 << 20);
  CLI::App app{"PanopticVDB: online panoptic 3D reconstruction as a linear assignment problem"};
  app.set_version_flag("--version", "panopticvdb " PVDB_VERSION);
  app.require_subcommand(1);
  pvdb::apps::add_reconstruct_command(app);
  pvdb::apps::add_mesh_command(app);
  pvdb::apps::add_info_command(app);
  pvdb::apps::add_evaluate_command(app);
  pvdb::apps::add_simulate_command(app);
  pvdb::apps::add_render_command(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
