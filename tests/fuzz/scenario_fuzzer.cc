// libFuzzer harness: io::parse_scenario on arbitrary bytes.
//
// The input is the text of a scenario file that lies in scenarios/ (so the
// shipped CSV-driven seeds find their CSV). Checked beyond "no crash, no
// sanitizer report, no exception out of the library":
//   - a rejection names the file and says what is wrong;
//   - an accepted scenario survives to_toml: parse_scenario(to_toml(s)) == s
//     (the contract in scenario.h).
//
// MARANGONI_FUZZ_AVOID (a comma-separated list) steers around known, reported
// bugs so that a long campaign gets past them; their reproducers stay in
// tests/fuzz/crashes/ and fail without it:
//   unicode    toml++ 3.3.0 reaches __builtin_unreachable on some non-ASCII
//              code points (upstream issues #190, #295): every byte >= 0x80
//              becomes 'x';
//   nesting    a table header or dotted key nested ~30,000 deep overflows the
//              stack in toml::parse: inputs with a line of more than 8,000
//              dots are skipped;
//   control    to_toml writes the control characters of a string (e.g. a
//              meta.description with "\u0000") raw, which TOML forbids: the
//              to_toml check is skipped for such scenarios;
//   roundtrip  skip the to_toml check altogether.
#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "marangoni/io/scenario.h"

namespace {

const std::string kFile = MARANGONI_SCENARIO_DIR "/fuzz.toml";

bool avoiding(const char* what) {
  static const std::string list = [] {
    const char* v = std::getenv("MARANGONI_FUZZ_AVOID");
    return "," + std::string(v ? v : "") + ",";
  }();
  return list.find("," + std::string(what) + ",") != std::string::npos;
}

bool deeply_dotted(const std::string& text) {
  std::size_t dots = 0;
  for (char c : text) {
    if (c == '\n') dots = 0;
    if (c == '.' && ++dots > 8000) return true;
  }
  return false;
}

bool has_control_character(const marangoni::io::Scenario& s) {
  for (const std::string* text : {&s.name, &s.description, &s.program.file, &s.path.file})
    for (char c : *text)
      if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) return true;
  return false;
}

}  // namespace

// Meshes (a disc domain, a Gmsh file) are capped at 2e4 nodes here: a valid
// 2e6-node disc takes longer than libFuzzer's 10 s per input under ASan.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  setenv("MARANGONI_MAX_MESH_NODES", "20000", 0);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace marangoni::io;
  std::string text(reinterpret_cast<const char*>(data), size);
  if (avoiding("unicode"))
    std::replace_if(
        text.begin(), text.end(), [](char c) { return static_cast<unsigned char>(c) >= 0x80; },
        'x');
  if (avoiding("nesting") && deeply_dotted(text)) return -1;  // -1: not added to the corpus
  Scenario scenario;
  ScenarioError error;
  if (!parse_scenario(text, kFile, &scenario, &error)) {
    if (error.file != kFile || error.message.empty()) __builtin_trap();
    return 0;
  }
  if (avoiding("roundtrip") || (avoiding("control") && has_control_character(scenario))) return 0;
  Scenario again;
  ScenarioError again_error;
  if (!parse_scenario(to_toml(scenario), kFile, &again, &again_error) || !(again == scenario))
    __builtin_trap();
  return 0;
}
