// panopticvdb: online panoptic 3D reconstruction on OpenVDB. See README.md for the commands.
#include <exception>
#include <iostream>

#include "apps/commands.h"

int main(int argc, char** argv) {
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
