// What the fuzz targets share: a scratch directory for the loaders that take a path.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <span>
#include <string>

namespace omniflow::fuzz {

/// A directory of this process's own, in memory where the machine has /dev/shm, so that
/// writing each input to a file costs no disk I/O. Removed when the fuzzer exits (libFuzzer ends
/// a run with exit(), which runs atexit handlers; a crash leaves it in place).
inline const std::filesystem::path& scratch_dir() {
  static const std::filesystem::path dir = [] {
    const std::filesystem::path base =
        std::filesystem::exists("/dev/shm") ? "/dev/shm" : std::filesystem::temp_directory_path();
    auto path = base / ("omniflow-fuzz-" + std::to_string(::getpid()));
    std::filesystem::create_directories(path);
    return path;
  }();
  // Registered once `dir` is built, so that the handler runs before its destructor.
  [[maybe_unused]] static const bool removed_at_exit =
      std::atexit([] {
        std::error_code ignored;
        std::filesystem::remove_all(scratch_dir(), ignored);
      }) == 0;
  return dir;
}

/// Writes `bytes` to `name` in the scratch directory and returns its path.
inline std::filesystem::path write_input(const std::string& name,
                                         std::span<const std::uint8_t> bytes) {
  const auto path = scratch_dir() / name;
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(bytes.data()),
             static_cast<std::streamsize>(bytes.size()));
  return path;
}

}  // namespace omniflow::fuzz
