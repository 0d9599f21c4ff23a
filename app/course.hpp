// The course (`actspline course`, issue 14): every lesson's commands run, their figures made,
// and one index.html that links each lesson's README, figures, charts and flipbooks.
#pragma once

#include "app/schema.hpp"

#include <string>
#include <vector>

namespace actspline::app {

struct CourseOptions {
  std::string lessons_dir;       ///< the lessons/ folder (each NN-name/ with checks.json)
  std::string repo_dir;          ///< where the lessons' commands run (their paths are relative)
  std::string binary;            ///< the actspline executable the commands run with
  std::string out_dir;           ///< DIR: DIR/index.html, DIR/NN-name/<run>/
  std::vector<std::string> only; ///< lesson numbers or names to build ("01", "03-sca-snakes")
  bool progress = false;         ///< a line per command on stdout
};

/// One lesson as the index shows it: its folder, title and idea from its README.
struct LessonInfo {
  std::string dir, name, title, idea, builds_on;
};

/// The lessons under `lessons_dir`, in order: folders whose name starts with a digit and that
/// hold a README.md and a checks.json.
std::vector<LessonInfo> find_lessons(const std::string& lessons_dir);

/// Runs every command of each lesson's checks.json (`runs`, the README's commands) with
/// `binary` from `repo_dir`, each into out_dir/<lesson>/<run>/ (its own --out), and writes
/// out_dir/index.html: per lesson its title, idea, a link to its README, and per command its
/// status, warnings, the command line and its figures (thumbnails linking to full size),
/// charts, contact sheets and flipbook. The page checks in the browser that every image loaded
/// (#image-check). Returns a summary (lessons, commands, failures, written files); a command
/// that fails is shown as failed on the page and counted, not thrown.
json build_course(const CourseOptions& opt);

/// The index page for what build_course ran (exposed for tests).
std::string course_page(const std::vector<LessonInfo>& lessons, const json& runs,
                        const std::string& out_dir);

} // namespace actspline::app
