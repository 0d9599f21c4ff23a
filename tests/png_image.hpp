// Reading back the PNG files the renderer writes: size and pixel colours, for the render tests.
#pragma once

#include <cairo.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>

namespace actspline::test {

/// A PNG file loaded into a Cairo image surface.
struct Image {
  cairo_surface_t* s = nullptr;
  explicit Image(const std::string& path) : s(cairo_image_surface_create_from_png(path.c_str())) {}
  ~Image() { cairo_surface_destroy(s); }
  Image(const Image&) = delete;
  Image& operator=(const Image&) = delete;
  bool ok() const { return cairo_surface_status(s) == CAIRO_STATUS_SUCCESS; }
  int width() const { return cairo_image_surface_get_width(s); }
  int height() const { return cairo_image_surface_get_height(s); }
  /// 0xRRGGBB of pixel (x, y) (the figures are opaque: premultiplication is the identity).
  unsigned at(int x, int y) const {
    cairo_surface_flush(s);
    const unsigned char* row =
        cairo_image_surface_get_data(s) + y * cairo_image_surface_get_stride(s);
    std::uint32_t p;
    std::memcpy(&p, row + 4 * x, 4);
    return p & 0xFFFFFF;
  }
};

/// True if colours a and b differ by at most tol in each channel.
inline bool near(unsigned a, unsigned b, int tol) {
  for (int sh = 0; sh <= 16; sh += 8)
    if (std::abs(int((a >> sh) & 0xFF) - int((b >> sh) & 0xFF)) > tol) return false;
  return true;
}

} // namespace actspline::test
