// A layering probe (tests/CMakeLists.txt, test build.layer_map): models/ sees every layer below it: this must compile against vkpose_models' include root.
#include "runtime/tensor.h"
#include "layers/linear.h"
#include "render/mesh.h"
#include "data/bop.h"
#include "models/vit.h"
