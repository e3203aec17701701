#pragma once
// Procedural indoor scenes from a seed: rooms with walls and floor (stuff) and furniture of the
// ScanNet benchmark classes (things) built from boxes and cylinders at realistic sizes, resting
// on the floor or hanging on walls; several instances of a class side by side (chairs around a
// table, rows of desks, cabinets and bookshelves).
#include <cstdint>
#include <string>
#include <vector>

#include "simulation/scene.h"

namespace pvdb::sim {

enum class SceneSize {
  kRoom,       // one living room, about 5 x 4 x 2.6 m, 10-14 objects
  kApartment,  // three or four rooms of different kinds joined by door openings
  kFloor       // a building floor: a corridor of about 30 m with a dozen rooms on both sides
};

// "room" | "apartment" | "floor"; anything else throws InputError naming --size.
SceneSize parse_scene_size(const std::string& text);
const char* to_string(SceneSize size);

// The raw categories the generator uses (its label table rows).
const std::vector<RawCategory>& raw_categories();

// The same (seed, size) gives the same scene on every platform. Vertices are at most 4 cm apart.
Scene generate_scene(std::uint64_t seed, SceneSize size, const std::string& name);

}  // namespace pvdb::sim
