// Torch archives (checkpoint.pt, policy.pt) written through the checked path of
// common/files.h and verified when read: a torch archive is a zip of stored members, each with
// its CRC-32, which LibTorch's reader does not check; every member's is checked here before
// LibTorch reads a byte, so a corrupted, truncated or foreign file is refused naming its path.
#pragma once

#include <torch/torch.h>

#include <string>

namespace galopp {

// Serializes the archive in memory, then writes it atomically (atomic_write_text): a full
// disk or a read-only folder is an error naming the path, never an abort, and the last good
// file stays.
void save_archive(torch::serialize::OutputArchive& archive, const std::string& path);

// Reads path (what: "checkpoint", "policy", for the messages), checks its zip structure and
// every member's CRC-32, and loads it onto device. ValueError naming the path and what is wrong.
void load_archive(torch::serialize::InputArchive& archive, const std::string& path, const torch::Device& device,
                  const std::string& what);

// The zip checks of load_archive on bytes already read (empty: sound), for the tests.
std::string archive_problem(const std::string& bytes);

}  // namespace galopp
