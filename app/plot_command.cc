#include <fmt/format.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <sys/wait.h>

#include "commands.h"
#include "marangoni/config.h"
#include "marangoni/io/archive.h"

namespace marangoni::app {
namespace {

namespace fs = std::filesystem;

// The installed script (share/marangoni), the build tree's copy beside the
// executable, or the source tree's.
std::string find_plot_script() {
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  std::vector<fs::path> candidates;
  if (!ec) {
    candidates.push_back(exe.parent_path() / "../share/marangoni/plot_archive.py");
    candidates.push_back(exe.parent_path() / "plot_archive.py");
  }
  candidates.push_back(fs::path(MARANGONI_SOURCE_DIR) / "app/plot_archive.py");
  for (const auto& c : candidates)
    if (fs::exists(c)) return fs::weakly_canonical(c).string();
  return "";
}

}  // namespace

int run_plot(const PlotArgs& args) {
  io::Archive archive;
  std::string error;
  if (!io::read_archive(args.archive, &archive, &error)) {
    fmt::print(stderr, "marangoni plot: {}\n", error);
    return kExitBadInput;
  }
  const std::string script = find_plot_script();
  if (script.empty()) {
    fmt::print(stderr, "marangoni plot: plot_archive.py is not installed beside marangoni\n");
    return kExitFailure;
  }
  const char* env = std::getenv("MARANGONI_PYTHON");
  const std::string python = env && *env ? env : "/usr/bin/python3";
  std::string out = args.output_dir;
  if (out.empty()) {
    const fs::path a(args.archive);
    out = (a.parent_path() / (a.stem().string() + "_plots")).string();
  }
  // fork/exec rather than system(): no shell sees the file names.
  const pid_t pid = fork();
  if (pid < 0) {
    fmt::print(stderr, "marangoni plot: cannot start {}\n", python);
    return kExitFailure;
  }
  if (pid == 0) {
    execl(python.c_str(), python.c_str(), script.c_str(), args.archive.c_str(), "--output-dir",
          out.c_str(), static_cast<char*>(nullptr));
    fmt::print(stderr, "marangoni plot: cannot run {} (install python3-matplotlib python3-h5py)\n",
               python);
    _exit(127);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    fmt::print(stderr, "marangoni plot: the plot script failed\n");
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace marangoni::app
