#include "render/canvas.hpp"

#include <cairo-pdf.h>
#include <cairo-svg.h>
#include <cairo.h>
#include <png.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <stdexcept>

// LeakSanitizer (the `--sanitize` build) reads this hook: fontconfig, Pango and PLplot keep
// process-wide caches (font configuration, font maps, driver tables) that they never free, which
// LSan would report as leaks at exit of every program that draws text. Only those libraries are
// exempt; leaks in actspline's own code are still reported. Unused in ordinary builds.
extern "C" const char* __lsan_default_suppressions() {
  return "leak:libfontconfig.so\n"
         "leak:libpango\n"
         "leak:libglib-2.0.so\n"
         "leak:libgobject-2.0.so\n"
         "leak:libharfbuzz.so\n"
         "leak:libplplot.so\n"
         "leak:libltdl.so\n"
         "leak:plplot5.15.0/drivers/\n";
}

namespace actspline::render {

namespace {
std::atomic<long> g_surfaces{0};

// Writes an ARGB32 image surface as PNG with libpng: RGB when every pixel is opaque (the
// figures paint a white background), else RGBA. zlib level 3 and the Sub filter on every row:
// on an 800-px 3D frame this took 12.6 ms against cairo_surface_write_to_png's 22.9 ms (libpng's
// defaults: level 6, each row's filter chosen among all five) for a file 1% larger (measured
// once with a throwaway program, 10 writes each). C style on purpose: libpng reports errors by
// longjmp, which must not cross C++ objects with destructors.
bool write_png(cairo_surface_t* s, const char* path) {
  cairo_surface_flush(s);
  const int w = cairo_image_surface_get_width(s), h = cairo_image_surface_get_height(s);
  const int stride = cairo_image_surface_get_stride(s);
  const unsigned char* data = cairo_image_surface_get_data(s);
  if (!data || w <= 0 || h <= 0) return false;
  int opaque = 1;
  for (int y = 0; y < h && opaque; ++y) {
    const std::uint32_t* px =
        reinterpret_cast<const std::uint32_t*>(data + std::size_t(y) * stride);
    for (int x = 0; x < w; ++x)
      if ((px[x] >> 24) != 0xFF) {
        opaque = 0;
        break;
      }
  }
  FILE* f = std::fopen(path, "wb");
  if (!f) return false;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  unsigned char* row = static_cast<unsigned char*>(std::malloc(std::size_t(4) * w));
  if (!png || !info || !row) {
    png_destroy_write_struct(&png, info ? &info : nullptr);
    std::free(row);
    std::fclose(f);
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    std::free(row);
    std::fclose(f);
    return false;
  }
  png_init_io(png, f);
  png_set_IHDR(png, info, png_uint_32(w), png_uint_32(h), 8,
               opaque ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_RGBA, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, 3);
  png_set_filter(png, 0, PNG_FILTER_SUB);
  png_write_info(png, info);
  for (int y = 0; y < h; ++y) {
    const std::uint32_t* px =
        reinterpret_cast<const std::uint32_t*>(data + std::size_t(y) * stride);
    unsigned char* o = row;
    for (int x = 0; x < w; ++x) {
      const unsigned a = px[x] >> 24;
      unsigned r = (px[x] >> 16) & 0xFF, g = (px[x] >> 8) & 0xFF, b = px[x] & 0xFF;
      if (!opaque && a > 0 && a < 255) // cairo stores premultiplied colour
        r = (r * 255 + a / 2) / a, g = (g * 255 + a / 2) / a, b = (b * 255 + a / 2) / a;
      *o++ = (unsigned char)r, *o++ = (unsigned char)g, *o++ = (unsigned char)b;
      if (!opaque) *o++ = (unsigned char)a;
    }
    png_write_row(png, row);
  }
  png_write_end(png, info);
  png_destroy_write_struct(&png, &info);
  std::free(row);
  return std::fclose(f) == 0;
}
} // namespace

void count_surface() {
  ++g_surfaces;
}

namespace {
thread_local double t_smallest_text = std::numeric_limits<double>::infinity();
}
double smallest_text_drawn() {
  const double s = t_smallest_text;
  t_smallest_text = std::numeric_limits<double>::infinity();
  return s;
}
long surfaces_created() {
  return g_surfaces.load();
}

double measure_text(const std::string& s, double size, bool bold) {
  struct Context {
    cairo_surface_t* surface;
    cairo_t* cr;
    Context() : surface(cairo_image_surface_create(CAIRO_FORMAT_ARGB32, 1, 1)) {
      count_surface();
      cr = cairo_create(surface);
    }
    ~Context() {
      cairo_destroy(cr);
      cairo_surface_destroy(surface);
    }
  };
  static thread_local Context ctx;
  cairo_select_font_face(ctx.cr, kFont, CAIRO_FONT_SLANT_NORMAL,
                         bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(ctx.cr, size);
  cairo_text_extents_t ext;
  cairo_text_extents(ctx.cr, s.c_str(), &ext);
  return ext.x_advance;
}

Canvas::Canvas(Format format, int width, int height, std::string path)
    : format_(format), path_(std::move(path)) {
  count_surface();
  switch (format) {
  case Format::Png:
    surface_ = cairo_image_surface_create(CAIRO_FORMAT_ARGB32, width, height);
    break;
  case Format::Svg:
    surface_ = cairo_svg_surface_create(path_.c_str(), width, height);
    break;
  case Format::Pdf:
    surface_ = cairo_pdf_surface_create(path_.c_str(), width, height);
    // Same scene, same file: an empty creation date leaves it out of the document information.
    cairo_pdf_surface_set_metadata(surface_, CAIRO_PDF_METADATA_CREATOR, "actspline");
    cairo_pdf_surface_set_metadata(surface_, CAIRO_PDF_METADATA_CREATE_DATE, "");
    break;
  }
  if (cairo_surface_status(surface_) != CAIRO_STATUS_SUCCESS) {
    const std::string why = cairo_status_to_string(cairo_surface_status(surface_));
    cairo_surface_destroy(surface_);
    throw std::runtime_error(path_ + ": cannot create the figure (" + why + ")");
  }
  cr_ = cairo_create(surface_);
  cairo_set_line_join(cr_, CAIRO_LINE_JOIN_ROUND);
  cairo_set_line_cap(cr_, CAIRO_LINE_CAP_ROUND);
}

Canvas::~Canvas() {
  if (cr_) cairo_destroy(cr_);
  if (surface_) cairo_surface_destroy(surface_);
}

void Canvas::move_to(double x, double y) {
  cairo_move_to(cr_, x, y);
}
void Canvas::line_to(double x, double y) {
  cairo_line_to(cr_, x, y);
}
void Canvas::close() {
  cairo_close_path(cr_);
}
void Canvas::circle(double x, double y, double r) {
  cairo_new_sub_path(cr_);
  cairo_arc(cr_, x, y, r, 0, 2 * M_PI);
  cairo_close_path(cr_);
}
void Canvas::rect(double x, double y, double w, double h) {
  cairo_rectangle(cr_, x, y, w, h);
}

void Canvas::arrow(double x, double y, double ux, double uy, double length, double hw, double head,
                   double head_hw) {
  const double nx = -uy, ny = ux; // left normal
  const double bx = x + ux * (length - head), by = y + uy * (length - head);
  cairo_move_to(cr_, x + nx * hw, y + ny * hw);
  cairo_line_to(cr_, bx + nx * hw, by + ny * hw);
  cairo_line_to(cr_, bx + nx * head_hw, by + ny * head_hw);
  cairo_line_to(cr_, x + ux * length, y + uy * length);
  cairo_line_to(cr_, bx - nx * head_hw, by - ny * head_hw);
  cairo_line_to(cr_, bx - nx * hw, by - ny * hw);
  cairo_line_to(cr_, x - nx * hw, y - ny * hw);
  cairo_close_path(cr_);
}

void Canvas::fill(Rgb c, double alpha, bool preserve) {
  cairo_set_source_rgba(cr_, c.r, c.g, c.b, alpha);
  preserve ? cairo_fill_preserve(cr_) : cairo_fill(cr_);
}

void Canvas::stroke(Rgb c, double alpha, double width, bool preserve, double dash) {
  cairo_set_source_rgba(cr_, c.r, c.g, c.b, alpha);
  cairo_set_line_width(cr_, width);
  if (dash > 0) {
    const double d[] = {dash, dash};
    cairo_set_dash(cr_, d, 2, 0);
  }
  preserve ? cairo_stroke_preserve(cr_) : cairo_stroke(cr_);
  if (dash > 0) cairo_set_dash(cr_, nullptr, 0, 0);
}

void Canvas::text(double x, double y, const std::string& s, double size, double align, bool bold) {
  cairo_select_font_face(cr_, kFont, CAIRO_FONT_SLANT_NORMAL,
                         bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr_, size);
  if (!s.empty()) t_smallest_text = std::min(t_smallest_text, size);
  cairo_text_extents_t ext;
  cairo_text_extents(cr_, s.c_str(), &ext);
  cairo_set_source_rgb(cr_, 0.1, 0.1, 0.1);
  cairo_move_to(cr_, x - align * ext.x_advance, y);
  cairo_show_text(cr_, s.c_str());
  cairo_new_path(cr_);
}

double Canvas::text_width(const std::string& s, double size, bool bold) {
  cairo_select_font_face(cr_, kFont, CAIRO_FONT_SLANT_NORMAL,
                         bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr_, size);
  cairo_text_extents_t ext;
  cairo_text_extents(cr_, s.c_str(), &ext);
  return ext.x_advance;
}

void Canvas::gradient_rect(double x, double y, double w, double h,
                           const std::vector<std::pair<double, Rgb>>& stops) {
  cairo_pattern_t* g = cairo_pattern_create_linear(x, 0, x + w, 0);
  for (const auto& [t, c] : stops) cairo_pattern_add_color_stop_rgb(g, t, c.r, c.g, c.b);
  cairo_rectangle(cr_, x, y, w, h);
  cairo_set_source(cr_, g);
  cairo_fill_preserve(cr_);
  cairo_pattern_destroy(g);
  cairo_set_source_rgb(cr_, 0.3, 0.3, 0.3);
  cairo_set_line_width(cr_, 0.8);
  cairo_stroke(cr_);
}

void Canvas::set_antialias(bool on) {
  cairo_set_antialias(cr_, on ? CAIRO_ANTIALIAS_DEFAULT : CAIRO_ANTIALIAS_NONE);
}

void Canvas::save_clip(double x, double y, double w, double h) {
  cairo_save(cr_);
  cairo_rectangle(cr_, x, y, w, h);
  cairo_clip(cr_);
}

void Canvas::restore() {
  cairo_restore(cr_);
}

void Canvas::finish() {
  if (finished_) return;
  finished_ = true;
  cairo_destroy(cr_);
  cr_ = nullptr;
  cairo_status_t st = CAIRO_STATUS_SUCCESS;
  if (format_ == Format::Png) {
    if (!write_png(surface_, path_.c_str())) st = CAIRO_STATUS_WRITE_ERROR;
  } else {
    cairo_surface_finish(surface_);
    st = cairo_surface_status(surface_);
  }
  cairo_surface_destroy(surface_);
  surface_ = nullptr;
  if (st != CAIRO_STATUS_SUCCESS)
    throw std::runtime_error(path_ + ": cannot write the figure (" + cairo_status_to_string(st) +
                             ")");
}

} // namespace actspline::render
