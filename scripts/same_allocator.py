"""The environment a baseline runs in beside `panopticvdb`, which turns on glibc's huge-page malloc
for itself (apps/huge_pages.h): the same tunable, so that both sides run on the same allocator. As
for panopticvdb, a GLIBC_TUNABLES of the caller's that names the tunable wins, other tunables are
kept, and PANOPTICVDB_HUGE_PAGES=0 leaves it off."""
import os

TUNABLE = "glibc.malloc.hugetlb"


def same_allocator_env(base=None):
    """A copy of `base` (default: os.environ) with glibc.malloc.hugetlb=1 added where panopticvdb
    would add it."""
    env = dict(os.environ if base is None else base)
    tunables = env.get("GLIBC_TUNABLES", "")
    named = any(pair.split("=", 1)[0] == TUNABLE for pair in tunables.split(":") if "=" in pair)
    if not named and env.get("PANOPTICVDB_HUGE_PAGES") != "0":
        env["GLIBC_TUNABLES"] = (tunables + ":" if tunables else "") + TUNABLE + "=1"
    return env
