// A layering probe (tests/CMakeLists.txt, test build.layer_map): layers/ may not see models/: this must not compile against vkpose_layers' include root.
#include "models/vit.h"
