// panopticvdb: online panoptic 3D reconstruction on OpenVDB. See README.md for the commands.
#include <malloc.h>

#include <exception>
#include <iostream>
#include <string>

#include "apps/commands.h"
#include "apps/huge_pages.h"

int main(int argc, char** argv) {
  // Whole runs, farm-bench medians of 6 alternated pairs: a floor tour (300 frames, 5 cm,
  // panoptic) 0.96x the wall time, a LiDAR street (100 scans, 10 cm) 0.94x; peak RSS +2-3 %.
  // Only the commands that hold maps, images or meshes: the re-execution doubles the 70 ms start.
  const std::string command = argc > 1 ? argv[1] : "";
  if (command == "reconstruct" || command == "simulate" || command == "evaluate" ||
      command == "mesh" || command == "render")
    pvdb::apps::reexec_with_huge_page_malloc(argv);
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
