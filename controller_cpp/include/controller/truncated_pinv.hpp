// Pseudo-inverse from the `rank` largest singular values of an SVD. The stereo
// image Jacobian of one point has rank 3 (four coordinates of a 3-D point), so
// the full pseudo-inverse would amplify the noise in its fourth direction.
#pragma once

#include <Eigen/Dense>

namespace ctrl {

template <typename Matrix>
Eigen::Matrix<double, Matrix::ColsAtCompileTime, Matrix::RowsAtCompileTime> truncated_pseudo_inverse(
    const Eigen::JacobiSVD<Matrix>& svd, int rank) {
  Eigen::Matrix<double, Matrix::ColsAtCompileTime, Matrix::RowsAtCompileTime> p;
  p.setZero();
  const auto& s = svd.singularValues();
  for (int k = 0; k < rank; ++k)
    if (s[k] > 1e-12 * s[0]) p += svd.matrixV().col(k) * svd.matrixU().col(k).transpose() / s[k];
  return p;
}

}  // namespace ctrl
