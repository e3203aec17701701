// Likelihoods from a contingency table: IoU, Gaussian fits, Bhattacharyya, row normalisation.
#include <catch2/catch.hpp>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "association/contingency.h"
#include "association/likelihood.h"

using namespace pvdb::association;

namespace {

// Two detections, targets {7, 9}: N = (10, 6), M = (8, 6), C = [[6, 2], [1, 4]].
Contingency hand_table() {
  Contingency t;
  t.num_detections = 2;
  t.targets = {7, 9};
  t.joint = {6, 2, 1, 4};
  t.detection_size = {10, 6};
  t.target_size = {8, 6};
  return t;
}

Moments moments_of(const std::vector<Eigen::Vector3d>& points) {
  Moments m;
  for (const auto& p : points) m.add(p.x(), p.y(), p.z());
  return m;
}

// The four corners of a 2 x 2 square in the plane z = z0, shifted by (dx, 0, 0).
std::vector<Eigen::Vector3d> square(double dx, double z0) {
  return {{dx, 0, z0}, {dx + 2, 0, z0}, {dx, 2, z0}, {dx + 2, 2, z0}};
}

}  // namespace

TEST_CASE("IoU of a hand-computed contingency table", "[likelihood]") {
  const Matrix iou = iou_matrix(hand_table());
  REQUIRE(iou.rows == 2);
  REQUIRE(iou.cols == 2);
  CHECK(iou(0, 0) == Approx(6.0 / 12.0));  // 6 / (10 + 8 - 6)
  CHECK(iou(0, 1) == Approx(2.0 / 14.0));  // 2 / (10 + 6 - 2)
  CHECK(iou(1, 0) == Approx(1.0 / 13.0));  // 1 / (6 + 8 - 1)
  CHECK(iou(1, 1) == Approx(4.0 / 8.0));   // 4 / (6 + 6 - 4)
}

TEST_CASE("IoU of an empty union is zero", "[likelihood]") {
  Contingency t;
  t.num_detections = 1;
  t.targets = {4};
  t.joint = {0};
  t.detection_size = {0};
  t.target_size = {0};
  REQUIRE(iou_matrix(t)(0, 0) == 0.0);
}

TEST_CASE("row normalisation gives a distribution over candidates", "[likelihood]") {
  const Matrix p = normalise_rows(iou_matrix(hand_table()));
  CHECK(p(0, 0) == Approx(7.0 / 9.0));  // 0.5 / (0.5 + 1/7)
  CHECK(p(0, 1) == Approx(2.0 / 9.0));
  CHECK(p(1, 0) == Approx(2.0 / 15.0));  // (1/13) / (1/13 + 1/2)
  CHECK(p(1, 1) == Approx(13.0 / 15.0));

  const Matrix with_zero_row{2, 3, {0, 0, 0, 0, 2, 6}};
  const Matrix q = normalise_rows(with_zero_row);
  CHECK(q.values == std::vector<double>{0, 0, 0, 0, 0.25, 0.75});
  CHECK(candidate_count(with_zero_row, 0) == 0);
  CHECK(candidate_count(with_zero_row, 1) == 2);
}

TEST_CASE("inconsistent tables are rejected", "[likelihood]") {
  Contingency t = hand_table();
  t.joint[0] = 11;  // more than N_0 = 10
  CHECK_THROWS_AS(iou_matrix(t), std::invalid_argument);
  t = hand_table();
  t.targets = {9, 7};
  CHECK_THROWS_AS(iou_matrix(t), std::invalid_argument);
  t = hand_table();
  t.targets = {0, 7};
  CHECK_THROWS_AS(iou_matrix(t), std::invalid_argument);
  t = hand_table();
  t.joint.pop_back();
  CHECK_THROWS_AS(iou_matrix(t), std::invalid_argument);
  t = hand_table();
  t.detection_moments.resize(2);  // target moments missing
  CHECK_THROWS_AS(iou_matrix(t), std::invalid_argument);
}

TEST_CASE("moments add and merge", "[likelihood]") {
  const auto a = moments_of({{1, 2, 3}, {-1, 0, 2}});
  CHECK(a.count == 2);
  CHECK(a.sum == std::array<double, 3>{0, 2, 5});
  CHECK(a.sum_outer == std::array<double, 6>{2, 2, 1, 4, 6, 13});
  Moments merged = moments_of({{1, 2, 3}});
  merged.merge(moments_of({{-1, 0, 2}}));
  CHECK(merged.count == a.count);
  CHECK(merged.sum == a.sum);
  CHECK(merged.sum_outer == a.sum_outer);
}

TEST_CASE("Gaussian fit of a planar set is regularised", "[likelihood]") {
  const Gaussian g = fit_gaussian(moments_of(square(0, 5)), 0.01);
  CHECK(g.mean.isApprox(Eigen::Vector3d(1, 1, 5)));
  Eigen::Matrix3d expected = Eigen::Vector3d(1.01, 1.01, 0.01).asDiagonal();
  CHECK((g.covariance - expected).norm() < 1e-12);
  CHECK(voxel_variance(0.06) == Approx(0.0003));
  CHECK_THROWS_AS(fit_gaussian(Moments{}, 0.01), std::invalid_argument);
  CHECK_THROWS_AS(fit_gaussian(moments_of(square(0, 0)), 0.0), std::invalid_argument);
}

TEST_CASE("Bhattacharyya coefficient on analytic cases", "[likelihood]") {
  const Gaussian planar = fit_gaussian(moments_of(square(0, 0)), 1e-4);
  CHECK(bhattacharyya_coefficient(planar, planar) == Approx(1.0));

  // Parallel planes 1 m apart, 1 cm thick (variance 1e-4 across): D_B = 1 / (8e-4) = 1250.
  const Gaussian far = fit_gaussian(moments_of(square(0, 1)), 1e-4);
  CHECK(bhattacharyya_distance(planar, far) == Approx(1250.0));
  CHECK(bhattacharyya_coefficient(planar, far) < 1e-300);

  // The same square shifted 10 m along x (variance 1 + 1e-4 along x): D_B = 100 / (8 * 1.0001).
  const Gaussian shifted = fit_gaussian(moments_of(square(10, 0)), 1e-4);
  CHECK(bhattacharyya_coefficient(planar, shifted) == Approx(std::exp(-12.5 / 1.0001)));

  // Equal isotropic covariances s^2 I, means d apart: D_B = d^2 / (8 s^2).
  Gaussian a, b;
  a.covariance = b.covariance = 0.5 * Eigen::Matrix3d::Identity();
  b.mean = Eigen::Vector3d(0, 2, 0);
  CHECK(bhattacharyya_distance(a, b) == Approx(1.0));
  CHECK(bhattacharyya_coefficient(a, b) == Approx(std::exp(-1.0)));

  // Same mean, covariances I and 4I: D_B = 1/2 ln(2.5^3 / sqrt(1 * 4^3)).
  Gaussian c, e;
  e.covariance = 4 * Eigen::Matrix3d::Identity();
  CHECK(bhattacharyya_distance(c, e) == Approx(0.5 * std::log(15.625 / 8.0)));

  Gaussian singular;
  singular.covariance = Eigen::Matrix3d::Zero();
  CHECK_THROWS_AS(bhattacharyya_distance(singular, c), std::invalid_argument);
}

TEST_CASE("Bhattacharyya matrix from table moments", "[likelihood]") {
  Contingency t = hand_table();
  t.detection_moments = {moments_of(square(3, 0)), Moments{}};
  t.target_moments = {moments_of(square(0, 0)), moments_of(square(3, 0))};
  const Matrix m = bhattacharyya_matrix(t, 1e-4);
  CHECK(m(0, 0) == Approx(std::exp(-9.0 / (8 * 1.0001))));  // 3 m apart, variance 1.0001 along x
  CHECK(m(0, 1) == Approx(1.0));
  CHECK(m(1, 0) == 0.0);  // an empty detection has no likelihood
  CHECK(m(1, 1) == 0.0);

  Contingency no_moments = hand_table();
  CHECK_THROWS_AS(bhattacharyya_matrix(no_moments, 1e-4), std::invalid_argument);
}
