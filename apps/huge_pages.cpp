#include "apps/huge_pages.h"

#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <string>

namespace pvdb::apps {

namespace {
constexpr const char* kTunable = "glibc.malloc.hugetlb";

// The value GLIBC_TUNABLES gives the tunable (":"-separated name=value pairs), or nullptr.
const char* tunable_value(const char* tunables) {
  const std::size_t length = std::strlen(kTunable);
  for (const char* p = tunables; p && *p;) {
    if (std::strncmp(p, kTunable, length) == 0 && p[length] == '=') return p + length + 1;
    p = std::strchr(p, ':');
    if (p) ++p;
  }
  return nullptr;
}
}  // namespace

void reexec_with_huge_page_malloc(char** argv) {
  const char* opt_out = std::getenv("PANOPTICVDB_HUGE_PAGES");
  if (opt_out && std::strcmp(opt_out, "0") == 0) return;
  const char* preload = std::getenv("LD_PRELOAD");
  if (preload && std::strstr(preload, "vgpreload")) return;
  const char* tunables = std::getenv("GLIBC_TUNABLES");
  if (tunable_value(tunables)) return;
  std::string value = std::string(kTunable) + "=1";
  if (tunables && *tunables) value = std::string(tunables) + ":" + value;
  if (setenv("GLIBC_TUNABLES", value.c_str(), 1) != 0) return;
  execv("/proc/self/exe", argv);
  // No /proc or no exec: go on with the default allocator, without the half-set tunable.
  if (tunables) {
    setenv("GLIBC_TUNABLES", tunables, 1);
  } else {
    unsetenv("GLIBC_TUNABLES");
  }
}

nlohmann::json allocator_json() {
  const char* tunables = std::getenv("GLIBC_TUNABLES");
  const char* value = tunable_value(tunables);
  // The value runs to the next ':' or the end.
  const bool on = value && value[0] == '1' && (value[1] == '\0' || value[1] == ':');
  return {{"huge_pages", on}, {"glibc_tunables", tunables ? tunables : ""}};
}

}  // namespace pvdb::apps
