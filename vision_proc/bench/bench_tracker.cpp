// Time per 320×240 RGB stereo pair through the detector (both LEDs, both
// images): min / median / max over repeats. Not a test: run it and record the
// numbers in bench/RESULTS.md.
//   build/bench/bench_tracker [repeats]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "synthetic.hpp"
#include "vision_proc/detector.hpp"

using namespace vision;
using namespace vision::testing;

int main(int argc, char** argv) {
  const int repeats = argc > 1 ? std::atoi(argv[1]) : 2000;
  Canvas left(320, 240, 3, kDark), right(320, 240, 3, kDark);
  left.draw(Disk{120.3, 80.6, 4, kRed});
  left.draw(Disk{200.1, 150.2, 4, kGreen});
  right.draw(Disk{110.8, 90.4, 4, kRed});
  right.draw(Disk{210.5, 140.9, 4, kGreen});
  const auto lb = left.quantize(3.0, 1), rb = right.quantize(3.0, 2);
  const ImageView lv = left.view(lb), rv = right.view(rb);
  Detector det(two_led_config());
  LedDetection out[2][2];
  std::vector<double> us(repeats);
  double checksum = 0;
  for (int i = 0; i < repeats; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    det.detect(lv, out[0]);
    det.detect(rv, out[1]);
    const auto t1 = std::chrono::steady_clock::now();
    us[i] = std::chrono::duration<double, std::micro>(t1 - t0).count();
    checksum += out[0][0].u + out[1][1].v;
  }
  std::sort(us.begin(), us.end());
  std::printf("bench_tracker: 320x240 RGB8 stereo pair, 2 LED classes, %d repeats\n", repeats);
  std::printf("  min %.1f us  median %.1f us  p99 %.1f us  max %.1f us  (checksum %.3f)\n", us.front(),
              us[repeats / 2], us[static_cast<int>(repeats * 0.99)], us.back(), checksum / repeats);
  std::printf("RESULT {\"pair_us_min\": %.2f, \"pair_us_median\": %.2f, \"pair_us_p99\": %.2f}\n", us.front(),
              us[repeats / 2], us[static_cast<int>(repeats * 0.99)]);
  return out[0][0].valid && out[1][1].valid ? 0 : 1;
}
