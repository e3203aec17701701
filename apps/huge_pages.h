#pragma once
// glibc's malloc on transparent huge pages (the tunable glibc.malloc.hugetlb=1, glibc >= 2.35):
// the map's leaves and the per-frame buffers then fault in 2 MB at a time instead of 4 kB.
// Tunables are read only when a process starts, so the command line sets it and executes itself
// again, once, before doing anything else. Outputs do not change; only the allocator does.

#include <nlohmann/json.hpp>

namespace pvdb::apps {

// Re-executes this program (/proc/self/exe, same arguments) with glibc.malloc.hugetlb=1 added to
// GLIBC_TUNABLES, unless GLIBC_TUNABLES already names glibc.malloc.hugetlb (the user's choice, or
// this process after its re-execution), PANOPTICVDB_HUGE_PAGES=0 is set, or the process runs under
// valgrind (which the new image would leave). Returns only when it did not re-execute.
void reexec_with_huge_page_malloc(char** argv);

// For report.json: {"huge_pages": whether glibc.malloc.hugetlb is 1, "glibc_tunables": the
// variable as this process was started with it ("" when unset)}.
nlohmann::json allocator_json();

}  // namespace pvdb::apps
