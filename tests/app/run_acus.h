#pragma once
// Runs the acus binary the way a user would, from the source tree (relative scenario and asset
// paths resolve), for the command-line tests. ACUS_BINARY and ACUS_SOURCE_DIR come from
// tests/CMakeLists.txt.

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace acus::test_support {

/// Exit code (-1 when acus did not exit normally) and what it printed.
struct AcusRun {
  int code = -1;
  std::string out, err;
};

/// The whole file as text ("" when it cannot be read).
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

/// `acus ARGS` with stdout and stderr captured in `dir`/stdout and `dir`/stderr (a directory
/// of the calling test's own: ctest runs tests in parallel).
inline AcusRun run_acus(const std::string& args, const std::filesystem::path& dir) {
  const std::filesystem::path out = dir / "stdout", err = dir / "stderr";
  const std::string cmd = std::string("cd '") + ACUS_SOURCE_DIR + "' && '" + ACUS_BINARY + "' " +
                          args + " >'" + out.string() + "' 2>'" + err.string() + "'";
  const int status = std::system(cmd.c_str());
  AcusRun r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

}  // namespace acus::test_support
