#include "stages/poisson_mesh/deterministic_arena.h"

#include <sys/mman.h>

#include <cstdint>
#include <cstdlib>

namespace closecap::internal {
namespace {

// Address space only (MAP_NORESERVE): pages are committed when touched.
constexpr std::size_t kReserve = std::size_t(64) << 30;  // 64 GiB
constexpr std::size_t kAlign = 64;

struct Arena {
  char* base = nullptr;
  std::size_t used = 0;
  std::size_t high_water = 0;
  bool tried = false;
};

Arena& TheArena() {
  static Arena arena;
  if (!arena.tried) {
    arena.tried = true;
    void* p = ::mmap(nullptr, kReserve, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE,
                     -1, 0);
    if (p != MAP_FAILED) arena.base = static_cast<char*>(p);
  }
  return arena;
}

bool InArena(const Arena& a, const void* p) {
  auto c = static_cast<const char*>(p);
  return a.base != nullptr && c >= a.base && c < a.base + kReserve;
}

}  // namespace

std::mutex& ArenaMutex() {
  static std::mutex m;
  return m;
}

void* ArenaAllocate(std::size_t bytes) {
  Arena& a = TheArena();
  std::size_t size = (bytes + kAlign - 1) / kAlign * kAlign;
  if (a.base != nullptr && a.used + size <= kReserve) {
    void* p = a.base + a.used;
    a.used += size;
    if (a.used > a.high_water) a.high_water = a.used;
    return p;
  }
  // No reservation possible (strict overcommit) or exhausted: still correct,
  // only no longer address-ordered.
  void* p = std::malloc(bytes == 0 ? 1 : bytes);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}

void ArenaDeallocate(void* p) {
  if (p == nullptr) return;
  if (!InArena(TheArena(), p)) std::free(p);
}

void ArenaReset() {
  Arena& a = TheArena();
  if (a.base != nullptr && a.high_water > 0) ::madvise(a.base, a.high_water, MADV_DONTNEED);
  a.used = 0;
  a.high_water = 0;
}

std::size_t ArenaBytesUsed() { return TheArena().used; }

}  // namespace closecap::internal
