// A layering probe (tests/CMakeLists.txt, test build.layer_map): render/ may not see data/: this must not compile against vkpose_render's include root.
#include "data/bop.h"
