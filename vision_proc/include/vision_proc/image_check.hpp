// Validation of an incoming image_t before the detector sees it.
#pragma once

#include <string>

#include "rig/image_t.hpp"
#include "vision_proc/detector.hpp"

namespace vision {

// Empty string and *view filled when `image` is a well-formed frame of the
// expected size; otherwise a one-line reason ("truncated data: ...").
std::string check_image(const rig::image_t& image, int expected_width, int expected_height, ImageView* view);

}  // namespace vision
