#include "powerflex/core/mode.h"

namespace powerflex {

const char* ToString(Mode mode) { return mode == Mode::kFixed ? "fixed" : "flexible"; }

}  // namespace powerflex
