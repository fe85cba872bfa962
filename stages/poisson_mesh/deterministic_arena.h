// A bump allocator over one reserved address range, used as CGAL_ALLOCATOR in
// poisson_mesh.cpp only.
//
// Why: CGAL's Poisson refinement and surface mesher break ties between cells
// and facets by comparing handles, i.e. memory addresses. With malloc the
// relative order of addresses depends on the heap's history, so a second
// reconstruction in the same process gave a different mesh. Addresses handed
// out by a bump allocator increase with allocation order, which the algorithm
// itself determines: the output becomes a function of the input alone.
// Deallocation is a no-op; Reset() releases everything (call it only when no
// arena memory is alive, i.e. between reconstructions, under ArenaMutex()).
#pragma once

#include <cstddef>
#include <cstdlib>
#include <mutex>
#include <new>

namespace closecap::internal {

void* ArenaAllocate(std::size_t bytes);
void ArenaDeallocate(void* p);
void ArenaReset();
std::mutex& ArenaMutex();
std::size_t ArenaBytesUsed();

template <typename T>
struct ArenaAllocator {
  using value_type = T;
  ArenaAllocator() noexcept = default;
  template <typename U>
  ArenaAllocator(const ArenaAllocator<U>&) noexcept {}  // NOLINT
  T* allocate(std::size_t n) { return static_cast<T*>(ArenaAllocate(n * sizeof(T))); }
  void deallocate(T* p, std::size_t) noexcept { ArenaDeallocate(p); }
  template <typename U>
  struct rebind {
    using other = ArenaAllocator<U>;
  };
  // Pre-C++20 style construct/destroy, which some CGAL containers call directly.
  template <typename U, typename... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
  template <typename U>
  void destroy(U* p) {
    p->~U();
  }
};
template <typename A, typename B>
bool operator==(const ArenaAllocator<A>&, const ArenaAllocator<B>&) {
  return true;
}
template <typename A, typename B>
bool operator!=(const ArenaAllocator<A>&, const ArenaAllocator<B>&) {
  return false;
}

}  // namespace closecap::internal
