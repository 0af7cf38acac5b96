/* LD_PRELOAD interposer for tests/test_export.py: counts every malloc, calloc, realloc and free
 * of the process (glibc's own implementations do the work, so no dlsym bootstrap is needed);
 * the harness reads the count through ospnn_test_allocation_calls before and after the steps. */
#include <stddef.h>

extern void *__libc_malloc(size_t size);
extern void *__libc_calloc(size_t count, size_t size);
extern void *__libc_realloc(void *ptr, size_t size);
extern void __libc_free(void *ptr);

static long calls; /* the interposer's counter, not the package's */

long ospnn_test_allocation_calls(void) { return __atomic_load_n(&calls, __ATOMIC_SEQ_CST); }

void *malloc(size_t size) {
  __atomic_add_fetch(&calls, 1, __ATOMIC_SEQ_CST);
  return __libc_malloc(size);
}

void *calloc(size_t count, size_t size) {
  __atomic_add_fetch(&calls, 1, __ATOMIC_SEQ_CST);
  return __libc_calloc(count, size);
}

void *realloc(void *ptr, size_t size) {
  __atomic_add_fetch(&calls, 1, __ATOMIC_SEQ_CST);
  return __libc_realloc(ptr, size);
}

void free(void *ptr) {
  __atomic_add_fetch(&calls, 1, __ATOMIC_SEQ_CST);
  __libc_free(ptr);
}
