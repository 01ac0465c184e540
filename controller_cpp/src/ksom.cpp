#include "controller/ksom.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <string>
#include <limits>
#include <stdexcept>
#include <tuple>

#include "controller/truncated_pinv.hpp"

namespace ctrl {

double Decay::at(double fraction) const {
  if (initial <= 0 || final <= 0) throw std::invalid_argument("decay: initial and final must be > 0");
  return initial * std::pow(final / initial, std::clamp(fraction, 0.0, 1.0));
}

int nearest_node(const std::vector<Vec4>& w, const Vec4& u) {
  int best = 0;
  double best_d = (w[0] - u).squaredNorm();
  for (int i = 1; i < static_cast<int>(w.size()); ++i) {
    const double d = (w[i] - u).squaredNorm();
    if (d < best_d) {
      best_d = d;
      best = i;
    }
  }
  return best;
}

namespace {

// exp(-k² / 2σ²) for k = 0..n-1: h on the lattice factorises over the axes.
void axis_kernel(double sigma, int n, std::vector<double>& out) {
  out.resize(n);
  for (int k = 0; k < n; ++k) out[k] = std::exp(-static_cast<double>(k * k) / (2 * sigma * sigma));
}

// sum[k] = Σ_i h_i · rows[i][k] for k < Len, node after node, in single precision (see sum_blocks).
template <int Len>
void accumulate(float* sum, const float* const* rows, const float* h, int count) {
  using Block = Eigen::Array<float, Len, 1>;
  Eigen::Map<Block, Eigen::Aligned16> acc(sum);
  acc = h[0] * Eigen::Map<const Block, Eigen::Aligned16>(rows[0]);   // count >= 1: no zeroing pass
  for (int i = 1; i < count; ++i) acc += h[i] * Eigen::Map<const Block, Eigen::Aligned16>(rows[i]);
}

}  // namespace

KsomTrainer::KsomTrainer(KsomModel& model, const ForwardMap& forward, const Vec6& q_min,
                         const Vec6& q_max, const TrainingSchedule& schedule)
    : model_(model), forward_(forward), q_min_(q_min), q_max_(q_max),
      w_inv_sqrt_(model.w_inv_sqrt()), schedule_(schedule) {
  if ((model.weights.array() <= 0).any()) throw std::invalid_argument("ksom: weights must be > 0");
  members_.reserve(model.size());
}

void KsomTrainer::neighbourhood(int winner, double sigma, double sigma_prime) {
  const Lattice& lat = model_.lattice;
  const int n_max = std::max({lat.nx, lat.ny, lat.nz});
  static thread_local std::vector<double> kh, khp;
  axis_kernel(sigma, n_max, kh);
  axis_kernel(sigma_prime, n_max, khp);
  const double cut = schedule_.h_cutoff;
  // Beyond this lattice distance both h and h' are below the cut-off.
  const int radius = static_cast<int>(std::ceil(std::max(sigma, sigma_prime) * std::sqrt(2 * std::log(1 / cut))));
  const auto c = lat.coords(winner);
  members_.clear();
  for (int i = std::max(0, c[0] - radius); i <= std::min(lat.nx - 1, c[0] + radius); ++i) {
    const int di = std::abs(i - c[0]);
    for (int j = std::max(0, c[1] - radius); j <= std::min(lat.ny - 1, c[1] + radius); ++j) {
      const int dj = std::abs(j - c[1]);
      const double hij = kh[di] * kh[dj], hpij = khp[di] * khp[dj];
      if (hij < cut && hpij < cut) continue;
      for (int k = std::max(0, c[2] - radius); k <= std::min(lat.nz - 1, c[2] + radius); ++k) {
        const int dk = std::abs(k - c[2]);
        const double h = hij * kh[dk], hp = hpij * khp[dk];
        if (h < cut && hp < cut) continue;
        members_.push_back({lat.index(i, j, k), h, hp});
      }
    }
  }
}

StepResult KsomTrainer::step(const Vec4& u_t, double fraction) {
  const double eps = schedule_.epsilon.at(fraction), eps_p = schedule_.epsilon_prime.at(fraction);
  const double cut = schedule_.h_cutoff;
  StepResult r;
  r.winner = nearest_node(model_.w, u_t);
  neighbourhood(r.winner, schedule_.sigma.at(fraction), schedule_.sigma_prime.at(fraction));

  // Coarse and fine moves, Eqs. (28), (29).
  double s = 0;
  Vec6 sum_theta = Vec6::Zero(), sum_a = Vec6::Zero();
  Mat64 sum_A = Mat64::Zero();
  for (const Member& m : members_) {
    if (m.h < cut) continue;
    const Mat64& A = model_.A[m.index];
    s += m.h;
    sum_theta.noalias() += m.h * model_.theta[m.index];
    sum_a.noalias() += m.h * (A * (u_t - model_.w[m.index]));
    sum_A.noalias() += m.h * A;
  }
  r.theta0 = ((sum_theta + w_inv_sqrt_.cwiseProduct(sum_a)) / s).cwiseMax(q_min_).cwiseMin(q_max_);
  r.v0 = forward_(r.theta0);
  const Vec6 fine = w_inv_sqrt_.cwiseProduct(sum_A * (u_t - r.v0)) / s;
  r.theta1 = (r.theta0 + fine).cwiseMax(q_min_).cwiseMin(q_max_);
  r.v1 = forward_(r.theta1);
  r.error_px = (u_t - r.v1).norm();

  // Updates with the old node values: w, θ and the gradient step of Eq. (27) for A.
  const Vec6 dtheta = r.theta1 - r.theta0;
  const Vec4 dv = r.v1 - r.v0;
  const double dv2 = dv.squaredNorm();
  const bool update_a = dv2 >= schedule_.min_dv_px * schedule_.min_dv_px;
  for (const Member& m : members_) {
    Vec4& w = model_.w[m.index];
    if (m.h_prime >= cut) {
      Mat64& A = model_.A[m.index];
      Vec6& theta = model_.theta[m.index];
      const double g = eps_p * m.h_prime;
      Vec6 correction = w_inv_sqrt_.cwiseProduct(A * (r.v0 - w));
      if (schedule_.max_correction_rad > 0) {
        const double largest = correction.cwiseAbs().maxCoeff();
        if (largest > schedule_.max_correction_rad) correction *= schedule_.max_correction_rad / largest;
      }
      if (update_a) {
        const Vec6 residual = w_inv_sqrt_.cwiseProduct(dtheta - w_inv_sqrt_.cwiseProduct(A * dv));
        A.noalias() += (g / dv2) * residual * dv.transpose();
      }
      theta += g * (r.theta0 - theta - correction);
      if (schedule_.clamp_nodes) theta = theta.cwiseMax(q_min_).cwiseMin(q_max_);
    }
    if (m.h >= cut) w += eps * m.h * (u_t - w);
  }
  return r;
}

Mat64 blended_a(const KsomModel& model, int centre, double sigma, double h_cutoff) {
  const auto c = model.lattice.coords(centre);
  double s = 0;
  Mat64 sum = Mat64::Zero();
  for (int idx = 0; idx < model.size(); ++idx) {
    const auto g = model.lattice.coords(idx);
    const double d2 = (g[0] - c[0]) * (g[0] - c[0]) + (g[1] - c[1]) * (g[1] - c[1]) + (g[2] - c[2]) * (g[2] - c[2]);
    const double h = std::exp(-d2 / (2 * sigma * sigma));
    if (h < h_cutoff) continue;
    s += h;
    sum += h * model.A[idx];
  }
  return sum / s;
}

KsomServoMap::KsomServoMap(const KsomModel& model, double servo_sigma, int null_rank)
    : model_(model),
      servo_sigma_(servo_sigma),
      null_rank_(null_rank),
      w_inv_sqrt_(model.w_inv_sqrt()),
      w_sqrt_(model.w_inv_sqrt().cwiseInverse()) {
  if (null_rank < 0 || null_rank > 4) throw std::invalid_argument("ksom servo: null_rank must be 0..4");
  const int n = model.size();
  const bool refined = !model.servo_refined.empty();
  if (refined && static_cast<int>(model.servo_refined.size()) != n)
    throw std::invalid_argument("ksom servo: the refined map has " + std::to_string(model.servo_refined.size()) +
                                " nodes, the model " + std::to_string(n));
  if (refined && model.refined_servo_sigma != servo_sigma)
    throw std::invalid_argument("ksom servo: the model was refined on-line with servo_sigma " +
                                std::to_string(model.refined_servo_sigma) + ", the controller is set to " +
                                std::to_string(servo_sigma));
  blended_.resize(n);
  servo_blocks_.assign(static_cast<size_t>(n) * kServoStride, 0.0f);
  coarse_.resize(n);
  null_.resize(n);
  offset_.resize(n);
  pinv_.resize(n);
  lattice_neighbours_.resize(n);
  std::vector<double> spacings;
  for (int idx = 0; idx < n; ++idx) {
    coarse_[idx] = w_inv_sqrt_.asDiagonal() * blended_a(model, idx, servo_sigma);
    blended_[idx] = refined ? model.servo_refined[idx] : coarse_[idx];
    offset_[idx] = model.theta[idx] - coarse_[idx] * model.w[idx];
    derive(idx);
    const auto c = model.lattice.coords(idx);
    for (int axis = 0; axis < 3; ++axis)
      for (int step : {-1, 1}) {
        auto g = c;
        g[axis] += step;
        if (g[0] < 0 || g[1] < 0 || g[2] < 0 || g[0] >= model.lattice.nx || g[1] >= model.lattice.ny ||
            g[2] >= model.lattice.nz)
          continue;
        const int j = model.lattice.index(g[0], g[1], g[2]);
        lattice_neighbours_[idx].push_back(j);
        if (j > idx) spacings.push_back((model.w[j] - model.w[idx]).norm());
      }
    std::vector<std::pair<double, int>> list;
    list.reserve(n);
    for (int j = 0; j < n; ++j) list.emplace_back((model.w[j] - model.w[idx]).norm(), j);
    std::sort(list.begin(), list.end());
    ranked_.emplace_back();
    ranked_.back().reserve(n);
    for (const auto& [dist, j] : list) ranked_.back().push_back({model.w[j], dist, j});
  }
  if (!spacings.empty()) {
    std::nth_element(spacings.begin(), spacings.begin() + spacings.size() / 2, spacings.end());
    spacing_ = std::max(1e-9, spacings[spacings.size() / 2]);
  }
  refined_ = refined;
}

void KsomServoMap::derive(int idx) {
  const Mat64 scaled = w_sqrt_.asDiagonal() * blended_[idx];
  // Projector onto the complement of the range of the scaled Ā_γ (the W
  // metric), mapped back to joints: computed per node, never per step.
  const Eigen::JacobiSVD<Mat64> svd(scaled, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix<double, 6, Eigen::Dynamic> ur = svd.matrixU().leftCols(null_rank_);
  const Mat66 ns = Mat66::Identity() - ur * ur.transpose();
  null_[idx] = w_inv_sqrt_.asDiagonal() * ns * w_sqrt_.asDiagonal();
  // Rank-r pseudo-inverse in the W metric: G = (W^{1/2}Ā)⁺_r W^{1/2}, so Ā G = I − N.
  pinv_[idx] = truncated_pseudo_inverse(svd, null_rank_) * w_sqrt_.asDiagonal();
  pack(idx);
}

void KsomServoMap::pack(int idx) {
  float* block = servo_blocks_.data() + static_cast<size_t>(idx) * kServoStride;
  Eigen::Map<Eigen::Matrix<float, 6, 4>>{block} = blended_[idx].cast<float>();
  Eigen::Map<Eigen::Matrix<float, 4, 6>>{block + kBlockA} = pinv_[idx].cast<float>();
  Eigen::Map<Eigen::Matrix<float, 6, 1>>{block + 2 * kBlockA} = offset_[idx].cast<float>();
}

KsomModel KsomServoMap::refined_model() const {
  KsomModel m = model_;
  m.servo_refined = blended_;
  m.refined_servo_sigma = servo_sigma_;
  return m;
}

void KsomServoMap::nearest(const Vec4& u, int start, int k, std::vector<std::pair<double, int>>& out) const {
  const auto& w = model_.w;
  const int n = model_.size();
  const int want = std::clamp(k + 1, 1, n);
  out.clear();
  if (start < 0 || start >= n || want > kMaxNearest) {
    for (int j = 0; j < n; ++j) out.emplace_back((w[j] - u).squaredNorm(), j);
    std::partial_sort(out.begin(), out.begin() + want, out.end());
    out.resize(static_cast<size_t>(want));
    examined_ = n;
    return;
  }
  const int count = nearest_fixed(u, start, want, near_d2_.data(), near_node_.data());
  for (int i = 0; i < count; ++i) out.emplace_back(near_d2_[i], near_node_[i]);
}

int KsomServoMap::nearest_fixed(const Vec4& u, int start, int want, double* d2, int* node) const {
  // Anchor: the start node itself (the previous winner: near u at servo rates;
  // any anchor gives the exact result, a far one only a longer scan).
  const double da = (model_.w[start] - u).norm();
  int examined = 0, count = 0;
  // Any node j among the `want` nearest has |w_j − u| <= D (the current want-th
  // distance), so |w_j − w_a| <= D + |u − w_a|: scanning a's list up to that bound is exact.
  // (|w_j − w_a| > da + D  ⇔  |w_j − w_a| > da and (|w_j − w_a| − da)² > D²: no square root.)
  for (const Ranked& r : ranked_[start]) {
    if (count == want) {
      const double gap = r.dist - da;
      if (gap > 0 && gap * gap > d2[want - 1]) break;
    }
    const double d = (r.w - u).squaredNorm();
    ++examined;
    int i;
    if (count < want) {
      i = count++;
    } else if (d < d2[want - 1]) {
      i = want - 1;
    } else {
      continue;
    }
    // ascending by (distance, node), as std::pair orders the brute-force result
    for (; i > 0 && (d < d2[i - 1] || (d == d2[i - 1] && r.node < node[i - 1])); --i) {
      d2[i] = d2[i - 1];
      node[i] = node[i - 1];
    }
    d2[i] = d;
    node[i] = r.node;
  }
  examined_ = examined;
  return count;
}

void KsomServoMap::winner_only(const Vec4& u, KsomBlend& out) const {
  out.A = blended_[out.winner];
  out.N = null_[out.winner];
  out.G = pinv_[out.winner];
  out.theta_map = offset_[out.winner] + coarse_[out.winner] * u;
  out.nodes = 1;
}

double KsomServoMap::kernel(const Vec4& u, int start, const KsomServoOptions& o, int& winner) const {
  kernel_count_ = 0;
  if (!o.continuous) {
    winner = this->winner(u, start);
    return 0;
  }
  const int n = model_.size();
  const int k = std::clamp(o.neighbours, 1, std::min(n, kMaxNearest - 1));
  double* d2 = near_d2_.data();
  int* node = near_node_.data();
  int found;
  if (start < 0 || start >= n) {
    std::vector<std::pair<double, int>> all;
    nearest(u, -1, k, all);
    found = static_cast<int>(all.size());
    for (int i = 0; i < found; ++i) std::tie(d2[i], node[i]) = all[static_cast<size_t>(i)];
  } else {
    found = nearest_fixed(u, start, std::min(k + 1, n), d2, node);
  }
  winner = node[0];
  const double rho = o.rho * spacing_;
  const double c = -1 / (2 * rho * rho);
  const int used = std::min(found, k);
  // The kernel of the k nodes and the (k+1)-th (its zero) at once, relative to the winner's (the
  // blend is normalised, so the common factor cancels; the winner's weight is 1, so no underflow
  // near the map): Eigen's vectorised float exp, no heap. Single precision (relative 1e-7) halves
  // the exp's cost against double's, whose Padé form divides (issue 14's step-cost goal).
  Eigen::Array<float, Eigen::Dynamic, 1, 0, kMaxNearest, 1> weights(static_cast<Eigen::Index>(found));
  for (int i = 0; i < found; ++i) weights[i] = static_cast<float>(c * (d2[i] - d2[0]));
  weights = weights.exp();
  const double base = found > used ? weights[used] : 0.0;
  double s = 0;
  for (int i = 0; i < used; ++i) {
    const double h = double(weights[i]) - base;
    if (h <= 0) continue;
    kernel_nodes_[kernel_count_] = node[i];
    kernel_h_[kernel_count_++] = h;
    s += h;
  }
  if (s <= 0 || !std::isfinite(s)) {  // k+1 nodes at one distance: the winner alone
    kernel_count_ = 0;
    return 0;
  }
  return s;
}

void KsomServoMap::sum_blocks(int length, float* sum) const {
  // Σ h_γ [Ā_γ | Ḡ_γ | offset_γ] in single precision (relative 1e-7, far below the map's own
  // error; an SSE register holds four floats against two doubles), node after node.
  std::array<const float*, 64> rows;
  std::array<float, 64> h;
  for (int i = 0; i < kernel_count_; ++i) {
    rows[i] = servo_blocks_.data() + static_cast<size_t>(kernel_nodes_[i]) * kServoStride;
    h[i] = static_cast<float>(kernel_h_[i]);
  }
  if (length == kBlockA)
    accumulate<kBlockA>(sum, rows.data(), h.data(), kernel_count_);
  else
    accumulate<kBlockNull>(sum, rows.data(), h.data(), kernel_count_);
}

Vec6 KsomServoMap::blended_theta_map(const float* sum, const Mat64& a, double inv, const Vec4& u) const {
  const Vec6 offset = Eigen::Map<const Eigen::Matrix<float, 6, 1>>(sum + 2 * kBlockA).cast<double>();
  if (!refined_) return inv * offset + a * u;
  Mat64 coarse = Mat64::Zero();
  for (int i = 0; i < kernel_count_; ++i) coarse.noalias() += kernel_h_[i] * coarse_[kernel_nodes_[i]];
  return inv * offset + Mat64(inv * coarse) * u;
}

void KsomServoMap::blend(const Vec4& u, int start, const KsomServoOptions& o, KsomBlend& out,
                         bool with_null) const {
  const bool need_null = with_null || o.null_gain > 0 || o.delay_compensation;
  const double s = kernel(u, start, o, out.winner);
  if (s <= 0) return winner_only(u, out);
  alignas(32) std::array<float, kBlockNull> sum;
  sum_blocks(need_null ? kBlockNull : kBlockA, sum.data());
  out.nodes = kernel_count_;
  const double inv = 1 / s;
  out.A = Eigen::Map<const Eigen::Matrix<float, 6, 4>>(sum.data()).cast<double>() * inv;
  if (need_null) {
    out.G = Eigen::Map<const Eigen::Matrix<float, 4, 6>>(sum.data() + kBlockA).cast<double>() * inv;
    out.theta_map = blended_theta_map(sum.data(), out.A, inv, u);
    // N = I − Ā Ḡ: at a node exactly the node's projector (Ā_γ G_γ = I − N_γ);
    // formed only for diagnostics — the law applies it to a vector (null_step).
    if (with_null) out.N = Mat66::Identity() - out.A * out.G;
  }
}

Vec6 KsomServoMap::coarse_move(const Vec4& u, int start, const KsomServoOptions& o, int& winner) const {
  const double s = kernel(u, start, o, winner);
  if (s <= 0) return offset_[winner] + coarse_[winner] * u;
  alignas(32) std::array<float, kBlockNull> sum;
  sum_blocks(kBlockNull, sum.data());
  const double inv = 1 / s;
  return blended_theta_map(sum.data(), Eigen::Map<const Eigen::Matrix<float, 6, 4>>(sum.data()).cast<double>() * inv,
                           inv, u);
}

namespace {

// Real parts of the task eigenvalues of G Ā (4×4, rank ≤ 3): the three largest in modulus.
double smallest_task_eigenvalue(const Eigen::Matrix<double, 4, 6>& g, const Mat64& a, int rank) {
  const Eigen::Matrix4d m = g * a;
  const Eigen::Vector4cd ev = Eigen::EigenSolver<Eigen::Matrix4d>(m, false).eigenvalues();
  std::array<std::complex<double>, 4> sorted{ev[0], ev[1], ev[2], ev[3]};
  std::sort(sorted.begin(), sorted.end(), [](auto x, auto y) { return std::abs(x) > std::abs(y); });
  double smallest = std::numeric_limits<double>::infinity();
  for (int i = 0; i < std::min(rank, 4); ++i) smallest = std::min(smallest, sorted[i].real());
  return smallest;
}

}  // namespace

RefineOutcome KsomServoMap::refine(const Vec4& u, int start, const KsomServoOptions& o, const Vec4& du,
                                   const Vec6& dtheta, const KsomRefineSettings& r) {
  if (null_rank_ < 1) throw std::invalid_argument("ksom refinement needs null_rank >= 1 (the task projector)");
  const double du2 = du.squaredNorm();
  if (du2 < r.min_du_px * r.min_du_px) return RefineOutcome::too_small;
  // A secant longer than a node spacing, or taken where no node is near, is not this map's to learn.
  if (du2 > spacing_ * spacing_) return RefineOutcome::outside;
  int winner = -1;
  const double s = kernel(u, start, o, winner);
  if ((model_.w[winner] - u).squaredNorm() > spacing_ * spacing_) return RefineOutcome::outside;
  std::array<int, 64> nodes{};
  std::array<double, 64> share{};   // h_γ / s
  int count = 0;
  if (s <= 0) {
    nodes[0] = winner;
    share[0] = 1;
    count = 1;
  } else {
    for (int i = 0; i < kernel_count_; ++i) {
      nodes[count] = kernel_nodes_[i];
      share[count++] = kernel_h_[i] / s;
    }
  }
  KsomBlend b;
  double sum_sq = 0;
  for (int i = 0; i < count; ++i) {
    b.A.noalias() += share[i] * blended_[nodes[i]];
    b.G.noalias() += share[i] * pinv_[nodes[i]];
    sum_sq += share[i] * share[i];
  }
  // (I − N) Δθ with the pull's leak-corrected N: a blended Ā Ḡ is not a
  // projector, and its leak would bias the fixed point away from Ā Δu = Δθ_task.
  const Vec6 dtheta_task = dtheta - b.null_step(dtheta, o.null_corrections);
  const Vec6 residual = dtheta_task - b.A * du;
  std::array<Mat64, 64> updated;
  for (int i = 0; i < count; ++i) {
    const Mat64& old = blended_[nodes[i]];
    Mat64 step = (r.rate * share[i] / (sum_sq * du2)) * residual * du.transpose();
    const double bound = r.max_change * old.norm();
    if (step.norm() > bound) step *= bound / step.norm();
    updated[i] = old + step;
    if (smallest_task_eigenvalue(pinv_[nodes[i]], updated[i], null_rank_) < r.min_eigenvalue)
      return RefineOutcome::not_positive;
  }
  for (int i = 0; i < count; ++i) {
    blended_[nodes[i]] = updated[i];
    derive(nodes[i]);
  }
  refined_ = true;
  return RefineOutcome::accepted;
}

int KsomServoMap::winner(const Vec4& u, int start) const {
  const auto& w = model_.w;
  if (start < 0 || start >= model_.size()) {
    examined_ = model_.size();
    return nearest_node(w, u);
  }
  int cur = start;
  double d_cur = (w[cur] - u).squaredNorm();
  examined_ = 1;
  // Descent over face neighbours: only shrinks the radius of the exact check below.
  for (bool moved = true; moved;) {
    moved = false;
    for (int j : lattice_neighbours_[cur]) {
      const double d = (w[j] - u).squaredNorm();
      ++examined_;
      if (d < d_cur) {
        d_cur = d;
        cur = j;
        moved = true;
      }
    }
  }
  // The nearest node n satisfies |w_n - w_cur| <= |w_n - u| + |u - w_cur| <= 2 |u - w_cur|:
  // all candidates (ties included) are in this prefix; ties go to the lowest index as
  // in nearest_node, so the result never depends on `start`.
  const double radius = 2 * std::sqrt(d_cur) * (1 + 1e-12) + 1e-12;
  int best = cur;
  double best_d = d_cur;
  for (const Ranked& r : ranked_[cur]) {
    if (r.dist > radius) break;
    const int j = r.node;
    if (j == cur) continue;
    const double d = (r.w - u).squaredNorm();
    ++examined_;
    if (d < best_d || (d == best_d && j < best)) {
      best_d = d;
      best = j;
    }
  }
  return best;
}

}  // namespace ctrl
