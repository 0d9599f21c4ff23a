// The one description of every scene parameter: default, unit and allowed range.
#pragma once

#include "app/schema.hpp"

namespace actspline::app {

/// The schema of a whole scene file.
const Schema& scene_schema();

} // namespace actspline::app
