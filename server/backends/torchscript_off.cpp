// backends/torchscript_off.cpp - a build without LibTorch (LIT_WITH_TORCH=OFF) refuses TorchScript files by name.
#include "backend.h"

namespace lit::server {

std::shared_ptr<const Backend> load_torchscript(const std::string& path, const BackendOptions&) {
    throw Error(path + ": a TorchScript archive, but this lit-server was built without LibTorch (LIT_WITH_TORCH=OFF); "
                       "rebuild with -DLIT_WITH_TORCH=ON and libtorch-dev, or serve a LIT checkpoint");
}

}  // namespace lit::server
