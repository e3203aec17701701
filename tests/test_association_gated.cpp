// The gated LAP (Method::kLap) on hand-made contingency tables: birth inside the optimisation
// against the paper's threshold after it, IoU over what the map knows, class agreement, parts of
// split detections, and the one-frame merge evidence.
#include <catch2/catch.hpp>

#include "association/merge_evidence.h"
#include "association/policy.h"

using namespace pvdb::association;
using Ids = std::vector<std::int32_t>;

namespace {

AssociationOptions lap() {
  AssociationOptions o;
  o.method = Method::kLap;
  o.lap.birth_iou = 0.15;
  return o;
}

AssociationOptions paper() {
  AssociationOptions o;
  o.method = Method::kHungarian;
  return o;
}

// Targets 10 and 20 (10 visible voxels each). d0 (10 voxels): 6 on t10, 4 on t20;
// d1 (3 voxels): 2 on t10. IoU: d0-t10 = 6/14 = 0.4286, d0-t20 = 4/16 = 0.25,
// d1-t10 = 2/11 = 0.1818. Raw sums: d0-t20 + d1-t10 = 0.4318 > d0-t10 = 0.4286.
Contingency contested() {
  Contingency t;
  t.num_detections = 2;
  t.targets = {10, 20};
  t.joint = {6, 4, 2, 0};
  t.detection_size = {10, 3};
  t.target_size = {10, 10};
  return t;
}

}  // namespace

TEST_CASE("the gated LAP keeps a detection's best pair where thresholding after the LAP loses it",
          "[lap]") {
  // Paper: P rows d0 (0.632, 0.368), d1 (1, 0); the LAP takes d0-t20 + d1-t10 (1.368), then
  // rejects d0-t20 (0.368 < 1/2) and keeps the sliver d1-t10 (1 >= 1/1).
  const AssociationResult p = associate(contested(), paper());
  CHECK(p.instance_for_detection == Ids{0, 10});
  // Raw-IoU floor after the LAP: the same pairing, then both rejected.
  AssociationOptions floor = paper();
  floor.min_likelihood = 0.25;
  CHECK(associate(contested(), floor).instance_for_detection == Ids{0, 0});
  // Gated: gains d0-t10 0.2786, d0-t20 0.1, d1-t10 0.0318; d0-t10 alone (0.2786) beats the
  // pairing (0.1318): d0 keeps t10, the sliver d1 starts a new instance.
  const AssociationResult g = associate(contested(), lap());
  CHECK(g.instance_for_detection == Ids{10, 0});
  CHECK(g.likelihood[0] == Approx(6.0 / 14.0));
  CHECK(g.threshold[0] == 0.15);
  CHECK(g.matches == 1);
  CHECK(g.new_instances == 1);
}

TEST_CASE("a rejected best pair falls back to the detection's second best target", "[lap]") {
  // IoU: d0-t1 = 5/17 = 0.294, d0-t2 = 3/12 = 0.25, d1-t1 = 6/14 = 0.4286. Gated gains
  // 0.144, 0.1, 0.279: d1-t1 + d0-t2 (0.379) beats d0-t1 alone (0.144), so d0 takes its second
  // best. The paper's LAP pairs the same, then rejects d0-t2 after the fact (P = 0.46 < 1/2).
  Contingency t;
  t.num_detections = 2;
  t.targets = {1, 2};
  t.joint = {5, 3, 6, 0};
  t.detection_size = {10, 8};
  t.target_size = {12, 5};
  const AssociationResult g = associate(t, lap());
  CHECK(g.instance_for_detection == Ids{2, 1});
  const AssociationResult p = associate(t, paper());
  CHECK(p.instance_for_detection[1] == 1);
  CHECK(p.instance_for_detection[0] == 0);
}

TEST_CASE("a lone sliver of overlap starts a new instance under the gate, matches under 1/n",
          "[lap]") {
  Contingency t;
  t.num_detections = 1;
  t.targets = {4};
  t.joint = {3};
  t.detection_size = {40};
  t.target_size = {30};  // IoU 3 / 67
  CHECK(associate(t, paper()).instance_for_detection == Ids{4});
  CHECK(associate(t, lap()).instance_for_detection == Ids{0});
}

TEST_CASE("the union counts only voxels the map has labelled, and pixels that are labelled",
          "[lap]") {
  // A detection of 100 voxels, 40 of them new to the map; 30 of the 60 mapped lie on target 7,
  // which has 50 visible voxels, 20 of them at void pixels.
  Contingency t;
  t.num_detections = 1;
  t.targets = {7};
  t.joint = {30};
  t.detection_size = {100};
  t.target_size = {50};
  CHECK(lap_scores(t, lap().lap, nullptr)(0, 0) == Approx(30.0 / 120.0));
  t.detection_mapped = {60};
  t.target_labelled = {30};
  CHECK(lap_scores(t, lap().lap, nullptr)(0, 0) == Approx(30.0 / 60.0));
  t.target_labelled = {31};  // more than C: fine; fewer than C is inconsistent
  CHECK_NOTHROW(check(t));
  t.target_labelled = {29};
  CHECK_THROWS_AS(check(t), std::invalid_argument);
}

TEST_CASE("class agreement: an established instance of another class needs more overlap", "[lap]") {
  // d0 (a table) overlaps chair instance 1 (IoU 0.3) and table instance 2 (IoU 0.25).
  Contingency t;
  t.num_detections = 1;
  t.targets = {1, 2};
  t.joint = {6, 5};
  t.detection_size = {20};
  t.target_size = {6, 5};  // IoU 6/20, 5/20
  MapEvidence e;
  e.detection_category = {7};
  e.target_votes = {{{5, 20.0}}, {{7, 20.0}}};
  // s = IoU (1 - 0.5 (1 - p)), p = (own + 0.5) / (20 + 1): 0.3 x 0.5119, 0.25 x 0.9881.
  const Matrix s = lap_scores(t, lap().lap, &e);
  CHECK(s(0, 0) == Approx(0.3 * (1 - 0.5 * (1 - 0.5 / 21))));
  CHECK(s(0, 1) == Approx(0.25 * (1 - 0.5 * (1 - 20.5 / 21))));
  CHECK(associate(t, lap(), &e).instance_for_detection == Ids{2});
  CHECK(associate(t, lap(), nullptr).instance_for_detection == Ids{1});  // no classes known
  // A fresh instance (one vote) is near neutral: p = 0.25 for the other class.
  e.target_votes = {{{5, 1.0}}, {{7, 1.0}}};
  CHECK(lap_scores(t, lap().lap, &e)(0, 0) == Approx(0.3 * (1 - 0.5 * 0.75)));
  e.detection_category = {7, 7};
  CHECK_THROWS_AS(associate(t, lap(), &e), std::invalid_argument);
}

TEST_CASE("a part of a split detection joins its target only when the target is usually whole",
          "[lap]") {
  // d0 covers 40 of target 3's 50 voxels; d1 (10 voxels) lies inside target 3 too.
  Contingency t;
  t.num_detections = 2;
  t.targets = {3};
  t.joint = {40, 10};
  t.detection_size = {40, 10};
  t.target_size = {50};
  MapEvidence e;
  e.detection_category = {5, 5};
  e.target_votes = {{{5, 9.0}}};
  e.target_whole_frames = {8};
  e.target_parted_frames = {1};
  AssociationOptions o = lap();
  CHECK(o.lap.containment == 0.8);   // on by default: d1 has all of its 10 voxels in t3
  CHECK(o.lap.parted_ratio == 3.0);  // and t3 was seen whole 8 > 3 x 1 times
  AssociationResult r = associate(t, o, &e);
  CHECK(r.instance_for_detection == Ids{3, 3});
  e.target_parted_frames = {3};  // whole 8 < 3 x 3: too often in parts, the part starts its own
  CHECK(associate(t, o, &e).instance_for_detection == Ids{3, 0});
  // A target matched whole in one frame only, with no part: too young to tell one object split
  // from two objects a first detection covered, so the part starts its own (default 2 frames).
  CHECK(o.lap.part_min_whole == 2);
  e.target_whole_frames = {1};
  e.target_parted_frames = {0};
  CHECK(associate(t, o, &e).instance_for_detection == Ids{3, 0});
  e.target_whole_frames = {2};
  CHECK(associate(t, o, &e).instance_for_detection == Ids{3, 3});
  o.lap.part_min_whole = 0;
  e.target_whole_frames = {1};
  CHECK(associate(t, o, &e).instance_for_detection == Ids{3, 3});
  o.lap.part_min_whole = 2;
  e.target_whole_frames = {8};
  e.target_parted_frames = {1};
  t.detection_size = {40, 13};  // 10 of 13 = 77 % inside: below the default 80 %
  CHECK(associate(t, o, &e).instance_for_detection == Ids{3, 0});
  t.detection_size = {40, 10};
  o.lap.containment = 0;  // off
  CHECK(associate(t, o, &e).instance_for_detection == Ids{3, 0});
  o.lap.containment = 0.5;
  r = associate(t, o, &e);
  CHECK(r.instance_for_detection == Ids{3, 3});
  CHECK(r.parted_targets == Ids{3});
  CHECK(r.whole_targets.empty());
  // Seen in parts as often as whole: two objects under one id, so the part starts its own.
  e.target_parted_frames = {8};
  CHECK(associate(t, o, &e).instance_for_detection == Ids{3, 0});
  o.lap.parted_ratio = 0.5;  // whole 8 > 0.5 x 8
  CHECK(associate(t, o, &e).instance_for_detection == Ids{3, 3});
  o.lap.parted_ratio = 1.0;
  // Another category never joins.
  e.target_parted_frames = {1};
  e.detection_category = {5, 7};
  CHECK(associate(t, o, &e).instance_for_detection == Ids{3, 0});
  // Alone, d0 matches whole.
  t.num_detections = 1;
  t.joint = {40};
  t.detection_size = {40};
  e.detection_category = {5};
  r = associate(t, o, &e);
  CHECK(r.whole_targets == Ids{3});
  CHECK(r.parted_targets.empty());
}

TEST_CASE("the weighted IoU counts each known voxel by its capped instance weight", "[lap]") {
  // One detection of 60 mapped voxels, 30 of them on target 7 (50 labelled voxels). The 30 shared
  // voxels hold 1 vote each (16 units), the detection's other 30 voxels 4 votes (an established
  // neighbour), the target's other 20 voxels 2 votes. Counted: IoU' = 30 / (60 + 50 - 30) = 0.375;
  // weighted: 480 / (480 + 1920 + 480 + 640 - 480) = 480 / 3040.
  Contingency t;
  t.num_detections = 1;
  t.targets = {7};
  t.joint = {30};
  t.detection_size = {100};
  t.target_size = {70};
  t.detection_mapped = {60};
  t.target_labelled = {50};
  t.joint_weight = {30 * 16};
  t.detection_mapped_weight = {30 * 16 + 30 * 64};
  t.target_labelled_weight = {30 * 16 + 20 * 32};
  REQUIRE_NOTHROW(check(t));
  LapOptions o = lap().lap;
  CHECK(o.weighted_iou);  // the default
  CHECK(lap_scores(t, o, nullptr)(0, 0) == Approx(480.0 / 3040.0));
  CHECK(lap_union_name(o) == "weighted");
  o.weighted_iou = false;
  CHECK(lap_scores(t, o, nullptr)(0, 0) == Approx(0.375));
  CHECK(lap_union_name(o) == "known");
  o.weighted_iou = true;
  o.known_union = false;  // the raw union ignores the weights too
  CHECK(lap_scores(t, o, nullptr)(0, 0) == Approx(30.0 / 140.0));
  CHECK(lap_union_name(o) == "all");
  // The tallies come together, beside N'_d and M'_t, each at least the voxels it counts (every
  // voxel counts at least 1 unit) and the joint within both sides.
  t.target_labelled_weight.clear();
  CHECK_THROWS_AS(check(t), std::invalid_argument);
  t.target_labelled_weight = {49};  // below M'_t = 50 voxels
  CHECK_THROWS_AS(check(t), std::invalid_argument);
  t.target_labelled_weight = {30 * 16 + 20 * 32};
  t.joint_weight = {29};  // below C = 30
  CHECK_THROWS_AS(check(t), std::invalid_argument);
  t.joint_weight = {30 * 16 + 20 * 32 + 1};  // above the target's
  CHECK_THROWS_AS(check(t), std::invalid_argument);
}

TEST_CASE("a target never matched since its birth is scored by voxel counts, not weights",
          "[lap]") {
  // A picture first mapped as wall: its detection holds 350 mapped voxels, 100 of them on the
  // picture's id born last frame (1 vote each, 16 units) and 250 on the wall (established, 64
  // units); the id's 100 labelled voxels are all inside. Weighted: 1600 / (1600 + 16000 + 1600 -
  // 1600) = 1 / 11, under the birth score; counted: 100 / (350 + 100 - 100) = 2 / 7.
  Contingency t;
  t.num_detections = 1;
  t.targets = {9};
  t.joint = {100};
  t.detection_size = {360};
  t.target_size = {100};
  t.detection_mapped = {350};
  t.target_labelled = {100};
  t.joint_weight = {100 * 16};
  t.detection_mapped_weight = {100 * 16 + 250 * 64};
  t.target_labelled_weight = {100 * 16};
  REQUIRE_NOTHROW(check(t));
  MapEvidence e;
  e.detection_category = {11};
  e.target_votes = {{{11, 1.0}}};  // agreement (1 + 0.5) / (1 + 1): a factor 1 - 0.5 * 0.25
  e.target_whole_frames = {0};
  e.target_parted_frames = {0};
  AssociationOptions o = lap();
  CHECK(o.lap.young_frames == 1);  // the default
  CHECK(lap_scores(t, o.lap, &e)(0, 0) == Approx(2.0 / 7.0 * 0.875));
  AssociationResult r = associate(t, o, &e);
  CHECK(r.instance_for_detection == Ids{9});
  // Matched once since (whole or in parts), the same target is scored by its weights: new.
  for (const auto& [whole, parted] : {std::pair{1, 0}, std::pair{0, 1}}) {
    e.target_whole_frames = {whole};
    e.target_parted_frames = {parted};
    CHECK(lap_scores(t, o.lap, &e)(0, 0) == Approx(1.0 / 11.0 * 0.875));
    CHECK(associate(t, o, &e).instance_for_detection == Ids{0});
  }
  // young_frames 2 still counts it after one match; 0 never counts.
  o.lap.young_frames = 2;
  CHECK(associate(t, o, &e).instance_for_detection == Ids{9});
  e.target_whole_frames = {0};
  e.target_parted_frames = {0};
  o.lap.young_frames = 0;
  CHECK(lap_scores(t, o.lap, &e)(0, 0) == Approx(1.0 / 11.0 * 0.875));
  CHECK(associate(t, o, &e).instance_for_detection == Ids{0});
  // Evidence without history reads as never matched; no evidence at all leaves the weights.
  o.lap.young_frames = 1;
  e.target_whole_frames.clear();
  e.target_parted_frames.clear();
  CHECK(lap_scores(t, o.lap, &e)(0, 0) == Approx(2.0 / 7.0 * 0.875));
  CHECK(lap_scores(t, o.lap, nullptr)(0, 0) == Approx(1.0 / 11.0));
}

TEST_CASE("instance weights are tallied capped, in sixteenths of a vote, at least one", "[lap]") {
  CHECK(vote_weight_units(0.0f, 4.0f) == 1);
  CHECK(vote_weight_units(0.01f, 4.0f) == 1);
  CHECK(vote_weight_units(1.0f, 4.0f) == 16);
  CHECK(vote_weight_units(2.5f, 4.0f) == 40);
  CHECK(vote_weight_units(9.0f, 4.0f) == 64);
  CHECK(vote_weight_units(-1.0f, 4.0f) == 1);
}

TEST_CASE(
    "merge evidence: one detection covering two targets, two detections holding two, exclusions",
    "[merge]") {
  // d0 covers targets 1 (20 of 24) and 2 (15 of 16): union IoU' 35 / (40 + 40 - 35) = 0.78
  // against the best part 20 / 44 = 0.45. d1 matched target 3, d0 matched target 1.
  Contingency t;
  t.num_detections = 2;
  t.targets = {1, 2, 3};
  t.joint = {20, 15, 0, 0, 0, 30};
  t.detection_size = {40, 30};
  t.target_size = {24, 16, 30};
  MergeOptions o;
  PairEvidence e = pair_evidence(t, {1, 3}, o);
  CHECK(e.together == std::vector<IdPair>{{1, 2}});
  CHECK(e.together_carried == std::vector<IdPair>{{1, 2}});  // d0 carries target 1
  CHECK(e.apart == std::vector<IdPair>{{1, 3}});
  // d0 carrying an id born this frame covers them all the same, but carries neither.
  e = pair_evidence(t, {12, 3}, o);
  CHECK(e.together == std::vector<IdPair>{{1, 2}});
  CHECK(e.together_carried.empty());
  e = pair_evidence(t, {1, 3}, o);
  // Target 2 only half inside: no evidence.
  t.target_size = {24, 31, 30};
  t.joint = {20, 15, 0, 0, 0, 30};
  e = pair_evidence(t, {1, 3}, o);
  CHECK(e.together.empty());
  CHECK_THROWS_AS(pair_evidence(t, {1}, o), std::invalid_argument);
  // With N', M' measured: target 1 has 12 of its 24 visible voxels at labelled pixels, all 12 in
  // d0; target 2 has 15 of 16 in d0. Union IoU' 27 / (40 + 28 - 27) = 0.66 against the best part
  // 15 / 41 = 0.37: together. Had target 1 60 visible voxels (a large instance seen mostly at
  // void pixels), its 12 in d0 are under half of M_t: not inside, though all of M'_t is.
  t.joint = {12, 15, 0, 0, 0, 30};
  t.target_size = {24, 16, 30};
  t.detection_mapped = {40, 30};
  t.target_labelled = {12, 16, 30};
  CHECK(pair_evidence(t, {1, 3}, o).together == std::vector<IdPair>{{1, 2}});
  t.target_size = {60, 16, 30};
  CHECK(pair_evidence(t, {1, 3}, o).together.empty());
  t.detection_mapped.clear();
  t.target_labelled.clear();
  // Seen apart whatever their size: target 3 with 6 visible voxels (< min_voxels), matched by d1.
  t.joint = {20, 15, 0, 0, 0, 6};
  t.target_size = {24, 16, 6};
  e = pair_evidence(t, {1, 3}, o);
  CHECK(e.together == std::vector<IdPair>{{1, 2}});
  CHECK(e.apart == std::vector<IdPair>{{1, 3}});

  // Exclusions: a matched target while another, matched to none, was in view with at least
  // min_voxels voxels, under `coverage` of them inside the matched one's detection. d0 matched
  // target 1; target 2 (matched to none) has 4 of its 16 visible voxels in d0: excluded by 1;
  // target 3 is matched (apart, not excluded). The untouched ids 7 (12 voxels) and 9 (9 < 10).
  t.joint = {20, 4, 0, 0, 0, 30};
  t.target_size = {24, 16, 30};
  t.untouched = {7, 9};
  t.untouched_size = {12, 9};
  e = pair_evidence(t, {1, 3}, o);
  CHECK(e.excluded == std::vector<IdPair>{{1, 2}, {1, 7}, {2, 3}, {3, 7}});
  // Target 2 with 8 of 16 inside d0 (half: inside) is excluded by d1's target 3 only.
  t.joint = {20, 8, 0, 0, 0, 30};
  CHECK(pair_evidence(t, {1, 3}, o).excluded == std::vector<IdPair>{{1, 7}, {2, 3}, {3, 7}});
  // d1 carries id 12, born this frame (not a target): no pair apart (one target matched), and
  // 12 excludes target 2 (none of it in d1) and the untouched 7, not target 3 (all in d1); target
  // 1 excludes 3 (carried by none now), 7 and the newborn 12.
  e = pair_evidence(t, {1, 12}, o);
  CHECK(e.apart.empty());
  CHECK(e.excluded == std::vector<IdPair>{{1, 3}, {1, 7}, {1, 12}, {2, 12}, {7, 12}});
  // Nothing matched: nothing excluded.
  CHECK(pair_evidence(t, {0, 0}, o).excluded.empty());
  t.untouched = {3, 9};  // an untouched id that is also a target
  CHECK_THROWS_AS(pair_evidence(t, {1, 3}, o), std::invalid_argument);
  t.untouched = {9, 7};  // not sorted
  CHECK_THROWS_AS(pair_evidence(t, {1, 3}, o), std::invalid_argument);
  t.untouched = {7};  // sizes of another length
  CHECK_THROWS_AS(pair_evidence(t, {1, 3}, o), std::invalid_argument);
  t.untouched.clear();
  t.untouched_size.clear();

  const MergeCandidate old{9, 50};
  CHECK_FALSE(should_merge(2, 0, old, old, true, o));
  o.min_together = 0;
  CHECK_FALSE(should_merge(0, 0, old, old, true, o));  // never covered together
  o.min_together = 3;
  CHECK(should_merge(3, 0, old, old, true, o));
  CHECK(should_merge(3, 1, old, old, true, o));
  CHECK_FALSE(should_merge(4, 3, old, old, true, o));  // 4 < 1.5 x 3
  CHECK(should_merge(6, 4, old, old, true, o));        // 6 = 1.5 x 4
  CHECK(should_merge(3, 0, {4, 4}, {4, 4}, true, o));
  // A young id, 3 matched frames of 5 since its first: more likely an object coming apart.
  CHECK_FALSE(should_merge(3, 0, old, {3, 5}, true, o));
  // An old one (3 matched frames of 40: a stale piece others' detections cover) merges, unless
  // the age rule is off.
  CHECK(should_merge(3, 0, old, {3, 40}, true, o));
  CHECK(should_merge(3, 0, old, {3, 30}, true, o));
  CHECK_FALSE(should_merge(3, 0, old, {3, 30}, false, o));  // another class: matched frames only
  CHECK(should_merge(3, 0, old, {4, 5}, false, o));
  CHECK_FALSE(should_merge(3, 0, old, {3, 29}, true, o));
  o.min_age_frames = 0;
  CHECK_FALSE(should_merge(3, 0, old, {3, 40}, true, o));
}

TEST_CASE(
    "merge evidence: a small piece wholly inside a large one's detection closes its shortfall",
    "[merge]") {
  // d0 holds all 84 visible voxels of target 1 and all 10 of target 2, 102 voxels in all: the
  // best part scores 84 / 102 = 0.824, the union 94 / 102 = 0.922, 0.098 better (under the
  // default margin 0.1) but 10 of the best part's 18 missing voxels found: 56 % of its shortfall.
  Contingency t;
  t.num_detections = 1;
  t.targets = {1, 2};
  t.joint = {84, 10};
  t.detection_size = {102};
  t.target_size = {84, 10};
  MergeOptions o;
  CHECK(o.union_margin == 0.1);
  CHECK(o.deficit_share == 0.3);
  CHECK(pair_evidence(t, {1}, o).together == std::vector<IdPair>{{1, 2}});
  o.deficit_share = 0.6;  // 56 % < 60 %
  CHECK(pair_evidence(t, {1}, o).together.empty());
  o.deficit_share = 0;  // off: the margin alone
  CHECK(pair_evidence(t, {1}, o).together.empty());
  o.union_margin = 0.09;
  CHECK(pair_evidence(t, {1}, o).together == std::vector<IdPair>{{1, 2}});
  // A detection of 120 voxels: the union finds 10 of the 36 missing (28 % < 30 %), 0.083 better.
  o = MergeOptions{};
  t.detection_size = {120};
  CHECK(pair_evidence(t, {1}, o).together.empty());
}
