// A layering probe (tests/CMakeLists.txt, test build.layer_map): models/ may not see label/ (siblings): this must not compile against vkpose_models' include root.
#include "label/geometry.h"
