#include "controller/joint_history.hpp"

namespace ctrl {

void JointHistory::add(std::int64_t utime, const Vec6& q) {
  if (count_ > 0 && utime <= utime_[(next_ + kCapacity - 1) % kCapacity]) return;  // out of order: dropped
  utime_[next_] = utime;
  q_[next_] = q;
  next_ = (next_ + 1) % kCapacity;
  if (count_ < kCapacity) ++count_;
}

std::optional<Vec6> JointHistory::at(std::int64_t utime) const {
  // Newest first: the image times asked for are a few statuses old.
  int later = -1;
  for (int i = 1; i <= count_; ++i) {
    const int k = (next_ - i + kCapacity) % kCapacity;
    if (utime_[k] == utime) return q_[k];
    if (utime_[k] < utime) {
      if (later < 0) return std::nullopt;   // newer than the newest status
      const double f = double(utime - utime_[k]) / double(utime_[later] - utime_[k]);
      return Vec6(q_[k] + f * (q_[later] - q_[k]));
    }
    later = k;
  }
  return std::nullopt;                      // older than the oldest status
}

}  // namespace ctrl
