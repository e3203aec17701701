// The paper's two votes on hand-computed values: eq. 1 (a voxel's instance id and weight) on its
// own and through the Mapper, eq. 2 (an instance's class from its class votes, void below theta)
// in the table, in mesh labels and across the instance table's JSON round trip.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "engine/integrator.h"
#include "engine/mapper.h"
#include "io/error.h"
#include "synthetic.h"

using namespace pvdb;
using pvdb::testing::Primitive;

namespace {

constexpr int kWall = 1, kFloor = 2, kChair = 5, kSofa = 6, kTable = 7;  // CategorySet::scannet20()

const Intrinsics kCamera = pvdb::testing::test_camera();

MapperOptions vote_options() {
  MapperOptions o;
  o.voxel_size = 0.04;
  o.with_color = false;
  return o;
}

// Integrates `scene` from the identity pose with segment i shown on primitive labelled[i].first's
// pixels (-1: no pixels).
FrameStats integrate_labelled(Mapper& mapper, const std::vector<Primitive>& scene, int frame,
                              const std::vector<std::pair<int, Segment>>& labelled) {
  const auto r = pvdb::testing::render(scene, kCamera, Eigen::Matrix4d::Identity());
  std::map<int, int> segment_of_primitive;
  std::vector<Segment> segments;
  for (std::size_t i = 0; i < labelled.size(); ++i) {
    if (labelled[i].first >= 0) segment_of_primitive[labelled[i].first] = static_cast<int>(i);
    segments.push_back(labelled[i].second);
  }
  const SegmentationFrame seg =
      pvdb::testing::segment_by_primitive(r, segment_of_primitive, segments);
  FrameInput in;
  in.frame_number = frame;
  in.depth = r.depth;
  in.intrinsics = kCamera;
  in.segmentation = &seg;
  return mapper.integrate(in);
}

struct Vote {
  std::int32_t id;
  float weight;
};

Vote vote(Vote v, std::int32_t observed, float w, VoteRule rule) {
  vote_once(v.id, v.weight, observed, w, rule);
  return v;
}

}  // namespace

TEST_CASE("eq. 1 transitions on hand values", "[votes][eq1]") {
  for (VoteRule rule : {VoteRule::kPaper, VoteRule::kReleased}) {
    // An unlabelled voxel (id 0, W 0) takes the first observation: W := w (= w - 0).
    CHECK(vote({0, 0.0f}, 5, 1.0f, rule).id == 5);
    CHECK(vote({0, 0.0f}, 5, 1.0f, rule).weight == 1.0f);
    // Same id: W += w.
    CHECK(vote({5, 2.0f}, 5, 0.5f, rule).id == 5);
    CHECK(vote({5, 2.0f}, 5, 0.5f, rule).weight == 2.5f);
    // Different id and W >= w: W -= w, the id stays (W = w reaches 0 and still stays).
    CHECK(vote({5, 2.0f}, 7, 1.5f, rule).id == 5);
    CHECK(vote({5, 2.0f}, 7, 1.5f, rule).weight == 0.5f);
    CHECK(vote({5, 2.0f}, 7, 2.0f, rule).id == 5);
    CHECK(vote({5, 2.0f}, 7, 2.0f, rule).weight == 0.0f);
  }
  // Different id and W < w: the id flips; W := w (paper) or W := w - W (released code).
  CHECK(vote({5, 0.5f}, 7, 2.0f, VoteRule::kPaper).id == 7);
  CHECK(vote({5, 0.5f}, 7, 2.0f, VoteRule::kPaper).weight == 2.0f);
  CHECK(vote({5, 0.5f}, 7, 2.0f, VoteRule::kReleased).id == 7);
  CHECK(vote({5, 0.5f}, 7, 2.0f, VoteRule::kReleased).weight == 1.5f);
  CHECK(vote({5, 0.0f}, 7, 1.0f, VoteRule::kReleased).weight == 1.0f);
}

TEST_CASE("eq. 1 through the Mapper: 3 x A then B, voxel by voxel", "[votes][eq1]") {
  // A plane at z = 1 on voxel centres (z index 25) fills the view; every frame labels all of it
  // with one stuff class (stuff ids need no association, so the observed id is known): wall (A)
  // three times, then floor (B). Each observation votes with w = 1:
  //   A: (A,1) (A,2) (A,3); B: (A,2) (A,1) (A,0) -- W = w is not below w -- then (B,1) (B,2).
  // With w = 1 and integer weights W < w means W = 0, so the released W := w - W agrees.
  const std::vector<Primitive> scene{{Primitive::kPlane, {0, 0, 1.0}, {0, 0, -1}, 1}};
  const std::vector<std::pair<int, float>> expected_a{{0, 1}, {0, 2}, {0, 3}, {0, 2},
                                                      {0, 1}, {0, 0}, {1, 1}, {1, 2}};
  for (bool released : {false, true}) {
    MapperOptions o = vote_options();
    o.released_vote = released;
    Mapper mapper(o);
    std::int32_t a = 0, b = 0;
    for (int i = 0; i < static_cast<int>(expected_a.size()); ++i) {
      const int category = i < 3 ? kWall : kFloor;
      const FrameStats s = integrate_labelled(mapper, scene, i, {{1, {category, false, 1.0f}}});
      REQUIRE(s.stuff_segments == 1);
      if (i == 0) a = mapper.sample({0, 0, 1.0}).instance;
      if (i == 3) b = static_cast<std::int32_t>(mapper.instances().size());
      INFO("released " << released << " frame " << i);
      for (const Eigen::Vector3d& p :
           {Eigen::Vector3d(0, 0, 1.0), Eigen::Vector3d(0.2, -0.12, 1.04)}) {
        const auto v = mapper.sample(p);
        CHECK(v.instance == (expected_a[i].first == 0 ? a : b));
        CHECK(v.instance_weight == expected_a[i].second);
      }
    }
    REQUIRE(a != b);
    REQUIRE(mapper.instances().size() == 2);
  }
}

TEST_CASE("eq. 2: class is the argmax when its share exceeds theta, else void", "[votes][eq2]") {
  InstanceTable t;
  const std::int32_t x = t.create_thing(0), y = t.create_thing(0), z = t.create_thing(0),
                     e = t.create_thing(0);
  for (int i = 0; i < 5; ++i) t.vote(x, kChair, 1.0, i);
  for (int i = 0; i < 4; ++i) t.vote(x, kSofa, 1.0, 5 + i);
  CHECK(t.class_of(x, 0.45) == kChair);  // 5 / 9 = 0.556
  CHECK(t.class_of(x, 0.56) == 0);       // 0.556 is not above 0.56
  for (int i = 0; i < 4; ++i) t.vote(y, kChair, 1.0, i);
  for (int i = 0; i < 3; ++i) {
    t.vote(y, kSofa, 1.0, i);
    t.vote(y, kTable, 1.0, i);
  }
  CHECK(t.class_of(y, 0.45) == 0);  // 4 / 10 = 0.4
  CHECK(t.class_of(y, 0.39) == kChair);
  // Exactly theta is not above it; a tie at a lower theta goes to the smaller category id.
  t.vote(z, kTable, 1.0, 0);
  t.vote(z, kSofa, 1.0, 0);
  CHECK(t.class_of(z, 0.5) == 0);
  CHECK(t.class_of(z, 0.45) == kSofa);
  // Scores as votes: chair 3 x 0.5 = 1.5, sofa 2 x 0.9 = 1.8: sofa's share 1.8 / 3.3 = 0.545.
  for (int i = 0; i < 3; ++i) t.vote(e, kChair, 0.5, i);
  for (int i = 0; i < 2; ++i) t.vote(e, kSofa, 0.9, i);
  CHECK(t.class_of(e, 0.45) == kSofa);
  CHECK(t.class_of(e, 0.55) == 0);
  // No votes, id 0 and unknown ids are void.
  CHECK(t.class_of(t.create_thing(1), 0.45) == 0);
  CHECK(t.class_of(0, 0.45) == 0);
  CHECK(t.class_of(99, 0.45) == 0);
  CHECK(t.find(x)->first_frame == 0);
  CHECK(t.find(x)->last_frame == 8);
}

TEST_CASE("eq. 2 through the Mapper: mesh labels follow the instance class", "[votes][eq2]") {
  // Two slabs facing the camera. A is segmented chair 5 times and sofa 4 times (and void in the
  // last frame); B chair 4, sofa 3, table 3 times. Scores: chair 0.5, the others 0.9.
  const std::vector<Primitive> scene{{Primitive::kBox, {-0.6, -0.3, 1.5}, {-0.1, 0.3, 1.7}, 1},
                                     {Primitive::kBox, {0.1, -0.3, 1.5}, {0.6, 0.3, 1.7}, 2}};
  auto category_a = [](int i) { return i < 5 ? kChair : kSofa; };
  auto category_b = [](int i) { return i < 4 ? kChair : (i < 7 ? kSofa : kTable); };
  auto score = [](int category) { return category == kChair ? 0.5f : 0.9f; };
  for (bool scores : {false, true}) {
    MapperOptions o = vote_options();
    o.scores_as_votes = scores;
    Mapper mapper(o);
    for (int i = 0; i < 10; ++i) {
      const int ca = category_a(i), cb = category_b(i);
      integrate_labelled(mapper, scene, i,
                         {{i < 9 ? 1 : -1, {ca, true, score(ca)}}, {2, {cb, true, score(cb)}}});
    }
    const std::int32_t a = mapper.sample({-0.36, 0, 1.52}).instance,
                       b = mapper.sample({0.36, 0, 1.52}).instance;
    REQUIRE(mapper.instances().size() == 2);
    REQUIRE(a != b);
    const InstanceRecord* ra = mapper.instances().find(a);
    const InstanceRecord* rb = mapper.instances().find(b);
    CHECK(ra->last_frame == 8);
    CHECK(rb->last_frame == 9);
    int expected_a = 0, expected_b = 0;
    if (!scores) {
      CHECK(ra->class_votes == std::map<int, double>{{kChair, 5.0}, {kSofa, 4.0}});
      CHECK(rb->class_votes == std::map<int, double>{{kChair, 4.0}, {kSofa, 3.0}, {kTable, 3.0}});
      expected_a = kChair;  // 5 / 9 = 0.556 > 0.45
      expected_b = 0;       // 4 / 10 = 0.4
    } else {
      CHECK(ra->class_votes.at(kChair) == Approx(2.5));
      CHECK(ra->class_votes.at(kSofa) == Approx(3.6));
      CHECK(rb->class_votes.at(kChair) == Approx(2.0));
      CHECK(rb->class_votes.at(kSofa) == Approx(2.7));
      CHECK(rb->class_votes.at(kTable) == Approx(2.7));
      expected_a = kSofa;  // 3.6 / 6.1 = 0.590
      expected_b = 0;      // 2.7 / 7.4 = 0.365
    }
    CHECK(mapper.instances().class_of(a, 0.45) == expected_a);
    CHECK(mapper.instances().class_of(b, 0.45) == expected_b);
    const Mesh mesh = mapper.mesh(MeshColor::kSemantic);
    int on_a = 0, on_b = 0;
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
      REQUIRE(mesh.labels[i] == mapper.instances().class_of(mesh.instances[i], 0.45));
      const Eigen::Vector3f& v = mesh.vertices[i];
      if (std::abs(v.z() - 1.5f) > 0.02f || std::abs(v.y()) > 0.2f) continue;
      if (std::abs(v.x() + 0.35f) < 0.15f) {
        ++on_a;
        REQUIRE(mesh.labels[i] == expected_a);
      }
      if (std::abs(v.x() - 0.35f) < 0.15f) {
        ++on_b;
        REQUIRE(mesh.labels[i] == expected_b);
      }
    }
    CHECK(on_a > 50);
    CHECK(on_b > 50);
  }
}

TEST_CASE("instance table JSON round trip keeps votes, frames and stuff ids", "[votes][json]") {
  InstanceTable t;
  const std::int32_t floor = t.stuff_id(kFloor, 0);
  const std::int32_t chair = t.create_thing(0);
  const std::int32_t wall = t.stuff_id(kWall, 2);
  t.vote(floor, kFloor, 1.0, 0);
  t.vote(chair, kChair, 0.75, 0);
  t.vote(chair, kSofa, 0.5, 3);
  t.vote(wall, kWall, 1.0, 2);
  const std::int32_t piece = t.create_thing(3);
  t.set_born_inside(piece, chair);
  t.set_voxel_counts({0, 120, 7, 33, 2});
  const nlohmann::json j = t.to_json(0.45);
  CHECK(j["instances"][1]["class"] == kChair);  // 0.75 / 1.25 = 0.6
  CHECK(j["instances"][1]["voxels"] == 7);
  CHECK(j["instances"][3]["born_inside"] == chair);
  CHECK_FALSE(j["instances"][1].contains("born_inside"));  // written only when set
  InstanceTable back = InstanceTable::from_json(nlohmann::json::parse(j.dump()), "instances.json");
  CHECK(back.to_json(0.45) == j);
  REQUIRE(back.size() == 4);
  CHECK(back.find(piece)->born_inside == chair);
  CHECK(back.find(chair)->born_inside == 0);
  CHECK(back.find(chair)->class_votes == std::map<int, double>{{kChair, 0.75}, {kSofa, 0.5}});
  CHECK(back.find(chair)->first_frame == 0);
  CHECK(back.find(chair)->last_frame == 3);
  CHECK(back.find(wall)->first_frame == 2);
  CHECK_FALSE(back.is_thing(floor));
  CHECK(back.thing_flags() == t.thing_flags());
  // Stuff keeps its id after the round trip; new things continue after the last id.
  CHECK(back.stuff_id(kFloor, 5) == floor);
  CHECK(back.stuff_id(kWall, 5) == wall);
  CHECK(back.create_thing(5) == 5);
  // Ids out of order name the source; so does a host outside the table or the instance itself.
  nlohmann::json bad = j;
  bad["instances"][0]["id"] = 2;
  REQUIRE_THROWS_AS(InstanceTable::from_json(bad, "broken.json"), InputError);
  REQUIRE_THROWS_WITH(InstanceTable::from_json(bad, "broken.json"), Catch::Contains("broken.json"));
  for (const int host : {5, -1, piece}) {
    nlohmann::json wrong = j;
    wrong["instances"][3]["born_inside"] = host;
    REQUIRE_THROWS_WITH(InstanceTable::from_json(wrong, "broken.json"),
                        Catch::Contains("broken.json") && Catch::Contains("born inside"));
  }
}

TEST_CASE(
    "merging moves the pair counts of the merged id, keeping the larger; covered-together pairs "
    "are listed",
    "[votes][merging]") {
  InstanceTable t;
  for (int i = 0; i < 5; ++i) t.create_thing(0);  // ids 1..5
  t.count_apart(1, 2);
  t.count_together(2, 3, true);
  t.count_together(2, 3, false);
  t.count_apart(2, 3);
  t.count_apart(3, 4);
  t.count_apart(3, 4);
  t.count_apart(2, 4);
  t.count_excluded(3, 4);
  t.count_excluded(3, 4);
  t.count_excluded(3, 4);
  t.count_excluded(2, 4);
  t.count_apart_touching(3, 4);
  t.count_apart_touching(2, 4);
  t.count_apart_touching(2, 4);
  t.count_together(4, 5, true);
  CHECK(t.pair_counts().at({2, 3}).together == 2);
  CHECK(t.pair_counts().at({2, 3}).together_carried == 1);
  using Pairs = std::set<std::pair<std::int32_t, std::int32_t>>;
  CHECK(t.together_pairs() == Pairs{{2, 3}, {4, 5}});
  // 3 into 2: (2,3) is dropped; (3,4) joins (2,4) with the larger count, 2 (the frame that
  // counted (2,4) may be one of the two that counted (3,4): a sum of 3 could count it twice).
  t.merge(3, 2);
  CHECK(t.pair_counts().size() == 3);
  CHECK(t.pair_counts().at({1, 2}).apart == 1);
  CHECK(t.pair_counts().at({2, 4}).apart == 2);
  CHECK(t.pair_counts().at({2, 4}).excluded == 3);
  CHECK(t.pair_counts().at({2, 4}).together == 0);
  CHECK(t.together_pairs() == Pairs{{4, 5}});
  // 5 into 1: (4,5) becomes (1,4), still covered together; the round trip keeps the list.
  t.merge(5, 1);
  // Ids that were merged lead to the one holding their voxels now; others are themselves.
  CHECK(t.surviving(3) == 2);
  CHECK(t.surviving(5) == 1);
  CHECK(t.surviving(4) == 4);
  CHECK(t.surviving(0) == 0);
  CHECK(t.pair_counts().at({1, 4}).together == 1);
  CHECK(t.pair_counts().at({1, 4}).together_carried == 1);
  CHECK(t.together_pairs() == Pairs{{1, 4}});
  nlohmann::json j = t.to_json(0.45);
  const InstanceTable back = InstanceTable::from_json(j, "instances.json");
  CHECK(back.together_pairs() == t.together_pairs());
  CHECK(back.pair_counts().size() == t.pair_counts().size());
  CHECK(back.pair_counts().at({2, 4}).excluded == 3);
  CHECK(back.pair_counts().at({1, 4}).together_carried == 1);
  CHECK(back.pair_counts().at({2, 4}).apart_touching == 2);  // (2,4)'s 2 against (3,4)'s 1
  // A table written before exclusions were counted: four entries a pair, the others read 0.
  for (auto& pair : j.at("pairs")) {
    pair.erase(6);
    pair.erase(5);
    pair.erase(4);
  }
  const InstanceTable old = InstanceTable::from_json(j, "instances.json");
  CHECK(old.pair_counts().at({2, 4}).apart == 2);
  CHECK(old.pair_counts().at({2, 4}).excluded == 0);
  CHECK(old.pair_counts().at({1, 4}).together_carried == 0);
  CHECK(old.pair_counts().at({2, 4}).apart_touching == 0);
}

TEST_CASE("saved map reloads the same instance table and labels", "[votes][json]") {
  const std::vector<Primitive> scene{{Primitive::kPlane, {0, 0, 2.0}, {0, 0, -1}, 1},
                                     {Primitive::kBox, {-0.3, -0.3, 1.4}, {0.3, 0.3, 1.6}, 2}};
  Mapper mapper(vote_options());
  for (int i = 0; i < 3; ++i)
    integrate_labelled(mapper, scene, i,
                       {{1, {kWall, false, 1.0f}}, {2, {i < 2 ? kTable : kChair, true, 0.8f}}});
  const auto path = std::filesystem::temp_directory_path() /
                    ("pvdb_test_votes_" + std::to_string(::getpid()) + ".vdb");
  mapper.save(path);
  const Mapper loaded = Mapper::load(path);
  std::filesystem::remove(path);
  CHECK(loaded.instances().to_json(0.45) == mapper.instances().to_json(0.45));
  CHECK(loaded.instances_json() == mapper.instances_json());
  const Mesh live = mapper.mesh(), again = loaded.mesh();
  REQUIRE(live.vertices.size() > 100);
  CHECK(again.instances == live.instances);
  CHECK(again.labels == live.labels);
  CHECK(mapper.instances().class_of(2, 0.45) == kTable);  // 1.6 / 2.4 = 0.667
}
