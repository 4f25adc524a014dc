// A layering probe (tests/CMakeLists.txt, test build.layer_map): data/ may not see models/: this must not compile against vkpose_data's include root.
#include "models/vit.h"
