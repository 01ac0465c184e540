#include "vision_proc/image_check.hpp"

#include <cstdint>

namespace vision {

std::string check_image(const rig::image_t& image, int expected_width, int expected_height, ImageView* view) {
  int bpp = 0;
  if (image.pixel_format == rig::image_t::GRAY8) bpp = 1;
  else if (image.pixel_format == rig::image_t::RGB8) bpp = 3;
  else return "unknown pixel format " + std::to_string(image.pixel_format);
  if (image.width != expected_width || image.height != expected_height)
    return "size " + std::to_string(image.width) + "x" + std::to_string(image.height) + " differs from the configured " +
           std::to_string(expected_width) + "x" + std::to_string(expected_height);
  if (image.row_stride < image.width * bpp)
    return "row_stride " + std::to_string(image.row_stride) + " < width*" + std::to_string(bpp);
  const std::int64_t needed = static_cast<std::int64_t>(image.row_stride) * image.height;
  if (image.size != needed || static_cast<std::int64_t>(image.data.size()) != needed)
    return "truncated data: " + std::to_string(image.data.size()) + " bytes (size field " + std::to_string(image.size) +
           "), row_stride*height = " + std::to_string(needed);
  *view = ImageView{image.data.data(), image.width, image.height, image.row_stride,
                    bpp == 3 ? PixelFormat::Rgb8 : PixelFormat::Gray8};
  return {};
}

}  // namespace vision
