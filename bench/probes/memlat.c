/* Memory latency probe: a random pointer chase over buffers of growing size (one 64-byte line
 * per step, huge pages asked for, as numpy's large arrays get them). It tells where a volume of a
 * given size is served from on this machine, which bounds what any ray caster can do with it.
 * There is no library for this; it is the classic lmbench-style chase, written out.
 *
 *   gcc -O2 bench/probes/memlat.c -o /tmp/memlat && /tmp/memlat
 */
#include <stdio.h>
#include <stdlib.h>
#include <sys/mman.h>
#include <time.h>

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

int main(void) {
    const size_t kib[] = {32, 256, 1024, 2048, 4096, 8192, 16384, 40960, 65536};
    for (size_t s = 0; s < sizeof kib / sizeof kib[0]; s++) {
        size_t bytes = kib[s] << 10, lines = bytes / 64;
        char *buf = aligned_alloc(2 << 20, bytes < (2 << 20) ? 2 << 20 : bytes);
        size_t *order = malloc(lines * sizeof *order);
        if (!buf || !order) return 1;
        madvise(buf, bytes, MADV_HUGEPAGE);
        for (size_t i = 0; i < lines; i++) order[i] = i;
        srand(1);
        for (size_t i = lines - 1; i > 0; i--) {
            size_t j = (size_t)rand() % (i + 1), t = order[i];
            order[i] = order[j];
            order[j] = t;
        }
        for (size_t i = 0; i < lines; i++) *(void **)(buf + order[i] * 64) = buf + order[(i + 1) % lines] * 64;
        void *p = buf + order[0] * 64;
        const long steps = 10000000;
        double t0 = now();
        for (long i = 0; i < steps; i++) p = *(void **)p;
        double ns = (now() - t0) / steps * 1e9;
        printf("%6zu KiB: %6.1f ns per dependent load%s\n", kib[s], ns, p ? "" : " ");
        free(order);
        free(buf);
    }
    return 0;
}
