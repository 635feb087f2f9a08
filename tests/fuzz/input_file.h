// The bytes of one fuzz input as a file, for the readers that take a path.
#pragma once

#include <sys/mman.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

namespace marangoni::fuzz {

// An anonymous in-memory file (memfd) reached through /proc/self/fd/N: no
// input touches the disk and parallel fuzzers never share a file. HDF5
// resolves that symlink to "/memfd:... (deleted)" and cannot open it, so
// kRegularFile gives a per-process file in $TMPDIR (default /tmp) instead,
// removed when the fuzzer exits normally.
class InputFile {
 public:
  enum Kind { kMemory, kRegularFile };
  explicit InputFile(Kind kind) {
    if (kind == kMemory) {
      fd_ = memfd_create("marangoni-fuzz", 0);
      path_ = "/proc/self/fd/" + std::to_string(fd_);
    } else {
      const char* dir = std::getenv("TMPDIR");
      // mkstemp replaces the six trailing X with a unique suffix.
      path_ = std::string(dir && *dir ? dir : "/tmp") + "/marangoni-fuzz-XXXXXX";
      fd_ = mkstemp(path_.data());
      unlink_ = true;
    }
    if (fd_ < 0) std::abort();  // the harness cannot run at all
  }
  InputFile(const InputFile&) = delete;
  InputFile& operator=(const InputFile&) = delete;
  ~InputFile() {
    close(fd_);
    if (unlink_) unlink(path_.c_str());
  }

  // Replaces the file's content with `data` and returns its path.
  const std::string& write(const std::uint8_t* data, std::size_t size) {
    if (ftruncate(fd_, 0) != 0) std::abort();
    std::size_t done = 0;
    while (done < size) {
      const ssize_t n = pwrite(fd_, data + done, size - done, off_t(done));
      if (n <= 0) std::abort();
      done += std::size_t(n);
    }
    return path_;
  }

 private:
  int fd_ = -1;
  std::string path_;
  bool unlink_ = false;
};

}  // namespace marangoni::fuzz
