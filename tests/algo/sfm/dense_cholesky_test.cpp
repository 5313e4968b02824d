// Tests for fovea/algo/sfm/dense_cholesky.hpp: solutions against Eigen's LLT, refusal of indefinite matrices.
#include "fovea/algo/sfm/dense_cholesky.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <catch2/catch.hpp>
#include <random>

TEST_CASE("choleskyFactor and choleskySolve agree with Eigen LLT", "[algo][sfm]") {
  std::mt19937 rng(9);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int size : {1, 2, 6, 17, 60}) {
    Eigen::MatrixXd B(size, size);
    for (int i = 0; i < size; ++i) {
      for (int j = 0; j < size; ++j) B(i, j) = n(rng);
    }
    const Eigen::MatrixXd A = B * B.transpose() + 0.1 * Eigen::MatrixXd::Identity(size, size);
    Eigen::VectorXd b(size);
    for (int i = 0; i < size; ++i) b(i) = n(rng);
    // Row-major copy with a stride wider than the matrix, upper triangle poisoned: only the lower one is read.
    const int stride = size + 3;
    std::vector<double> a(static_cast<std::size_t>(size * stride), 0.0);
    for (int i = 0; i < size; ++i) {
      for (int j = 0; j < size; ++j) a[static_cast<std::size_t>(i * stride + j)] = j <= i ? A(i, j) : 1e300;
    }
    REQUIRE(fovea::sfm::choleskyFactor<double>(a.data(), size, static_cast<std::size_t>(stride)));
    Eigen::VectorXd x = b;
    fovea::sfm::choleskySolve<double>(a.data(), size, static_cast<std::size_t>(stride), x.data());
    const Eigen::VectorXd ref = A.llt().solve(b);
    INFO("size " << size);
    REQUIRE((x - ref).norm() < 1e-9 * (1.0 + ref.norm()));
    REQUIRE((A * x - b).norm() < 1e-9 * (1.0 + b.norm()));
  }
}

TEST_CASE("choleskyFactor refuses indefinite and non-finite matrices", "[algo][sfm]") {
  double indefinite[4] = {1.0, 0.0, 2.0, 1.0};  // [[1 2] [2 1]]: eigenvalues 3 and -1
  REQUIRE_FALSE(fovea::sfm::choleskyFactor<double>(indefinite, 2, 2));
  double nan_matrix[1] = {std::nan("")};
  REQUIRE_FALSE(fovea::sfm::choleskyFactor<double>(nan_matrix, 1, 1));
  double zero[1] = {0.0};
  REQUIRE_FALSE(fovea::sfm::choleskyFactor<double>(zero, 1, 1));
}
