#pragma once
// The map's storage: OpenVDB grids sharing one topology and one transform. Voxel centres sit at
// integer index coordinates (world = voxel_size * ijk). A voxel is observed iff its weight > 0;
// observed voxels are active in every grid, unobserved ones hold the background values.
// Heavy: this pulls in OpenVDB's core headers, so include it from .cpp files; engine/mapper.h is
// the light way in.
#include <cstdint>
#include <string>
#include <vector>

#include <openvdb/openvdb.h>

namespace pvdb {

struct MapSettings {
  double voxel_size = 0.05;
  double truncation = 0.15;  // metres; tsdf background is +truncation
  bool with_color = true;
};

// Leaf pointers of every grid at one origin: the unit of parallel work.
struct LeafSet {
  openvdb::FloatTree::LeafNodeType* tsdf = nullptr;
  openvdb::FloatTree::LeafNodeType* weight = nullptr;
  openvdb::Int32Tree::LeafNodeType* instance = nullptr;
  openvdb::FloatTree::LeafNodeType* instance_weight = nullptr;
  openvdb::Vec3STree::LeafNodeType* color = nullptr;  // null when the map has no colour
};

// Marks the voxels whose bits are set in `words` (8 words; bit n of the mask = voxel offset n)
// active in the leaf's tsdf, weight, instance and instance_weight, and in its colour when
// `with_color` (and the map has colour). Returns how many were not active before (newly observed).
std::size_t mark_observed(const LeafSet& leaf, const std::uint64_t* words, bool with_color);

struct MapGrids {
  MapSettings settings;
  openvdb::FloatGrid::Ptr tsdf, weight, instance_weight;
  openvdb::Int32Grid::Ptr instance;
  openvdb::Vec3SGrid::Ptr color;  // null when settings.with_color is false

  // Empty grids named tsdf, weight, instance, instance_weight (+ color) with one transform.
  static MapGrids create(const MapSettings& settings);

  // Creates the leaves at these origins (multiples of 8) in every grid, serially; returns their
  // leaf pointers in the order given. Existing leaves are returned as they are; when `created`
  // is given it receives the origins of the leaves this call made.
  std::vector<LeafSet> touch_leaves(const std::vector<openvdb::Coord>& origins,
                                    std::vector<openvdb::Coord>* created = nullptr);

  // Removes, from every grid, the leaves at these origins that hold no observed voxel, and the
  // internal nodes that are left empty, so the topology depends on the observed voxels only.
  // Invalidates LeafSet pointers to them. Returns how many leaves were removed.
  std::size_t prune_unobserved(const std::vector<openvdb::Coord>& origins);

  std::size_t leaf_count() const;
  std::size_t observed_voxel_count() const;  // active voxels
  // Bytes held by the four core grids (tsdf, weight, instance, instance_weight), and with colour.
  std::size_t core_memory_bytes() const;
  std::size_t memory_bytes() const;
};

}  // namespace pvdb
