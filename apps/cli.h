// The galopp command line (apps/galopp.cpp), callable from main and from the Python module.
#pragma once

#include <memory>

#include "train/distributed.h"

namespace galopp {

// argv as main's. group: the data-parallel collective of this process (made by
// torch.distributed in Python), or nullptr: the command makes its own from the environment.
int cli_main(int argc, char** argv, std::shared_ptr<Collective> group = nullptr);

}  // namespace galopp
