// Template part of ksom.hpp.
#pragma once

#include "controller/prng.hpp"

namespace ctrl {

template <typename GridFeatures>
KsomModel initial_model(const Lattice& lattice, const Vec6& weights, const InitSettings& init,
                        GridFeatures grid_point, Prng& prng) {
  KsomModel m;
  m.lattice = lattice;
  m.weights = weights;
  const int n = lattice.size();
  m.w.resize(n);
  m.theta.resize(n);
  m.A.resize(n);
  for (int idx = 0; idx < n; ++idx) {
    const auto c = lattice.coords(idx);
    m.w[idx] = grid_point(c[0], c[1], c[2]);
    for (int j = 0; j < 6; ++j) m.theta[idx][j] = init.theta_centre[j] + init.theta_noise * prng.normal();
    for (int r = 0; r < 6; ++r)
      for (int col = 0; col < 4; ++col) m.A[idx](r, col) = init.a_noise * prng.normal();
  }
  return m;
}

}  // namespace ctrl
