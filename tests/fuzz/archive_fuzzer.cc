// libFuzzer harness: io::read_archive on arbitrary bytes, given to it as a
// file. The seeds are small archives written by `marangoni simulate` and
// `marangoni mpc` (seeds/archive/, made by make_archive_seeds.sh). Checked
// beyond "no crash, no sanitizer report, no exception out of the library"
// (an archive that declares a huge dataset must be refused, not allocated):
// a rejection names the file.
#include <cstdint>
#include <string>

#include "input_file.h"
#include "marangoni/io/archive.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace marangoni::io;
  static marangoni::fuzz::InputFile file(marangoni::fuzz::InputFile::kRegularFile);
  const std::string& path = file.write(data, size);
  Archive archive;
  std::string error;
  if (!read_archive(path, &archive, &error)) {
    if (error.rfind(path, 0) != 0) __builtin_trap();
  }
  return 0;
}
