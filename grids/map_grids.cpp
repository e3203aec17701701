#include "grids/map_grids.h"

#include <tbb/task_group.h>

namespace pvdb {

std::size_t mark_observed(const LeafSet& leaf, const std::uint64_t* words, bool with_color) {
  std::size_t newly = 0;
  for (int w = 0; w < 8; ++w) {
    if (!words[w]) continue;
    newly +=
        __builtin_popcountll(words[w] & ~leaf.weight->getValueMask().getWord<std::uint64_t>(w));
    auto mark = [&](auto* node) {
      if (node) node->getValueMask().template getWord<std::uint64_t>(w) |= words[w];
    };
    mark(leaf.tsdf), mark(leaf.weight), mark(leaf.instance), mark(leaf.instance_weight);
    if (with_color) mark(leaf.color);
  }
  return newly;
}

MapGrids MapGrids::create(const MapSettings& settings) {
  openvdb::initialize();
  MapGrids m;
  m.settings = settings;
  auto transform = openvdb::math::Transform::createLinearTransform(settings.voxel_size);
  m.tsdf = openvdb::FloatGrid::create(static_cast<float>(settings.truncation));
  m.tsdf->setName("tsdf");
  m.tsdf->setGridClass(openvdb::GRID_LEVEL_SET);
  m.weight = openvdb::FloatGrid::create(0.0f);
  m.weight->setName("weight");
  m.instance = openvdb::Int32Grid::create(0);
  m.instance->setName("instance");
  m.instance_weight = openvdb::FloatGrid::create(0.0f);
  m.instance_weight->setName("instance_weight");
  std::vector<openvdb::GridBase::Ptr> grids{m.tsdf, m.weight, m.instance, m.instance_weight};
  if (settings.with_color) {
    m.color = openvdb::Vec3SGrid::create(openvdb::Vec3s(0, 0, 0));
    m.color->setName("color");
    grids.push_back(m.color);
  }
  for (auto& g : grids) g->setTransform(transform);
  return m;
}

std::vector<LeafSet> MapGrids::touch_leaves(const std::vector<openvdb::Coord>& origins,
                                            std::vector<openvdb::Coord>* created) {
  std::vector<LeafSet> leaves(origins.size());
  // Topology changes within one tree are serial, but the grids are separate trees: one task per
  // grid (new leaves are allocated and filled there, the larger part of this stage).
  auto touch = [&](auto& grid, auto member) {
    auto acc = grid->getAccessor();
    for (std::size_t i = 0; i < origins.size(); ++i) leaves[i].*member = acc.touchLeaf(origins[i]);
  };
  tbb::task_group tasks;
  tasks.run([&] {
    if (created) {
      auto acc = tsdf->getConstAccessor();
      for (const openvdb::Coord& o : origins)
        if (!acc.probeConstLeaf(o)) created->push_back(o);
    }
    touch(tsdf, &LeafSet::tsdf);
  });
  tasks.run([&] { touch(weight, &LeafSet::weight); });
  tasks.run([&] { touch(instance, &LeafSet::instance); });
  if (color) tasks.run([&] { touch(color, &LeafSet::color); });
  touch(instance_weight, &LeafSet::instance_weight);
  tasks.wait();
  return leaves;
}

namespace {

// Removes the leaf at o and then each internal node above it that this leaves without children
// or active tiles, so the tree's topology (and the .vdb bytes) depends only on the observed
// voxels, not on which empty leaves were allocated and pruned on the way.
template <typename TreeT>
void remove_leaf(TreeT& tree, const openvdb::Coord& o) {
  using Upper = typename TreeT::RootNodeType::ChildNodeType;
  using Lower = typename Upper::ChildNodeType;
  const auto& background = tree.background();
  delete tree.template stealNode<typename TreeT::LeafNodeType>(o, background, false);
  const Lower* lower = tree.template probeConstNode<Lower>(o);
  if (!lower || !lower->getChildMask().isOff() || !lower->getValueMask().isOff()) return;
  delete tree.template stealNode<Lower>(o, background, false);
  const Upper* upper = tree.template probeConstNode<Upper>(o);
  if (!upper || !upper->getChildMask().isOff() || !upper->getValueMask().isOff()) return;
  delete tree.template stealNode<Upper>(o, background, false);
  tree.root().eraseBackgroundTiles();  // the inactive tile stealNode left in the root's table
}

}  // namespace

std::size_t MapGrids::prune_unobserved(const std::vector<openvdb::Coord>& origins) {
  std::size_t removed = 0;
  for (const openvdb::Coord& o : origins) {
    const auto* leaf = tsdf->tree().probeConstLeaf(o);
    if (!leaf || !leaf->isEmpty()) continue;
    remove_leaf(tsdf->tree(), o);
    remove_leaf(weight->tree(), o);
    remove_leaf(instance->tree(), o);
    remove_leaf(instance_weight->tree(), o);
    if (color) remove_leaf(color->tree(), o);
    ++removed;
  }
  return removed;
}

std::size_t MapGrids::leaf_count() const { return tsdf->tree().leafCount(); }

std::size_t MapGrids::observed_voxel_count() const { return weight->tree().activeVoxelCount(); }

std::size_t MapGrids::core_memory_bytes() const {
  return tsdf->memUsage() + weight->memUsage() + instance->memUsage() + instance_weight->memUsage();
}

std::size_t MapGrids::memory_bytes() const {
  return core_memory_bytes() + (color ? color->memUsage() : 0);
}

}  // namespace pvdb
