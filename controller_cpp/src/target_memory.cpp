#include "controller/target_memory.hpp"

#include <cmath>

namespace ctrl {

int TargetMemory::fill(rig::vision_features_t& f) {
  if (f.n_cameras != 2 || f.n != 4 || f.target.size() != 4 || f.source_utime.size() != 2 ||
      f.ee_valid.size() != 2 || f.target_valid.size() != 2)
    return 0;
  for (int c = 0; c < 2; ++c)
    if (f.target_valid[c]) {
      const int o = 1 - c;
      seen_utime_[c] = f.source_utime[c];
      seen_[c] = {f.target[2 * c], f.target[2 * c + 1]};
      partner_known_[c] = f.target_valid[o];
      partner_[c] = {f.target[2 * o], f.target[2 * o + 1]};
    }
  if (!f.paired || !f.ee_valid[0] || !f.ee_valid[1] || (!f.target_valid[0] && !f.target_valid[1])) return 0;
  int filled = 0;
  for (int c = 0; c < 2; ++c) {
    if (f.target_valid[c] || seen_utime_[c] == kNever || f.source_utime[c] - seen_utime_[c] > memory_us_) continue;
    const int o = 1 - c;
    if (!partner_known_[c] ||
        std::hypot(f.target[2 * o] - partner_[c][0], f.target[2 * o + 1] - partner_[c][1]) > max_shift_px_)
      continue;
    f.target[2 * c] = seen_[c][0];
    f.target[2 * c + 1] = seen_[c][1];
    f.target_valid[c] = true;
    ++filled;
  }
  return filled;
}

}  // namespace ctrl
