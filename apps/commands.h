#pragma once
// Each subcommand registers itself on the root CLI11 app; main() runs the chosen one.
#include <CLI/CLI.hpp>

namespace pvdb::apps {

void add_reconstruct_command(CLI::App& app);
void add_mesh_command(CLI::App& app);
void add_info_command(CLI::App& app);
void add_evaluate_command(CLI::App& app);
void add_simulate_command(CLI::App& app);
void add_render_command(CLI::App& app);

}  // namespace pvdb::apps
