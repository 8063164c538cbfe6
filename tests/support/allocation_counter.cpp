#include "tests/support/allocation_counter.hpp"

#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

// ThreadSanitizer's runtime defines the global operator new and delete itself (strongly: a
// second definition does not link), so under it the counter takes the sanitizer's malloc hook,
// which sees every allocation its allocator makes, operator new's included.
#ifdef LIDAR_HIL_SANITIZE_THREAD
#define LIDAR_HIL_COUNT_BY_SANITIZER_HOOK 1
#include <sanitizer/allocator_interface.h>
#endif

namespace {

std::atomic<int> g_scopes{0};
std::atomic<long> g_allocations{0};

#ifdef LIDAR_HIL_COUNT_BY_SANITIZER_HOOK
void on_malloc(const volatile void* /*p*/, std::size_t /*size*/) {
  if (g_scopes.load(std::memory_order_relaxed) > 0) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
  }
}
void on_free(const volatile void* /*p*/) {}  // the runtime takes the pair or neither
#else

void* counted(std::size_t size, std::size_t align) {
  if (g_scopes.load(std::memory_order_relaxed) > 0) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
  }
  if (size == 0) {
    size = 1;
  }
  void* p = align <= alignof(std::max_align_t)
                ? std::malloc(size)
                : std::aligned_alloc(align, ((size + align - 1) / align) * align);
  if (p == nullptr) {
    throw std::bad_alloc();
  }
  return p;
}

void* counted_nothrow(std::size_t size, std::size_t align) noexcept {
  try {
    return counted(size, align);
  } catch (...) {
    return nullptr;
  }
}

#endif  // LIDAR_HIL_COUNT_BY_SANITIZER_HOOK

}  // namespace

namespace lidar_hil::test_support {

CountAllocations::CountAllocations() {
#ifdef LIDAR_HIL_COUNT_BY_SANITIZER_HOOK
  static const bool hooked = __sanitizer_install_malloc_and_free_hooks(on_malloc, on_free) != 0;
  if (!hooked) {
    std::abort();  // no hook slot left: counting would silently see nothing
  }
#endif
  g_allocations.store(0);
  g_scopes.fetch_add(1);
}
CountAllocations::~CountAllocations() { g_scopes.fetch_sub(1); }
long CountAllocations::allocations() const { return g_allocations.load(); }

}  // namespace lidar_hil::test_support

#ifndef LIDAR_HIL_COUNT_BY_SANITIZER_HOOK
constexpr std::size_t kDefaultAlign = alignof(std::max_align_t);

void* operator new(std::size_t size) { return counted(size, kDefaultAlign); }
void* operator new[](std::size_t size) { return counted(size, kDefaultAlign); }
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  return counted_nothrow(size, kDefaultAlign);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  return counted_nothrow(size, kDefaultAlign);
}
void* operator new(std::size_t size, std::align_val_t align) {
  return counted(size, static_cast<std::size_t>(align));
}
void* operator new[](std::size_t size, std::align_val_t align) {
  return counted(size, static_cast<std::size_t>(align));
}
void* operator new(std::size_t size, std::align_val_t align, const std::nothrow_t&) noexcept {
  return counted_nothrow(size, static_cast<std::size_t>(align));
}
void* operator new[](std::size_t size, std::align_val_t align, const std::nothrow_t&) noexcept {
  return counted_nothrow(size, static_cast<std::size_t>(align));
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
#endif  // !LIDAR_HIL_COUNT_BY_SANITIZER_HOOK
