/* c_harness.c: drive the exported controller over stdin/stdout (for the sanitizer build and timing).
 *
 *   c_harness            reads measured roll angles (rad, whitespace separated; "nan", "inf" too)
 *                        until EOF and prints one torque (N*m, %.17g) per line, then
 *                        "fallbacks N" and "rejected N"
 *   c_harness --init-twice  the same after calling cwstab_init twice without cwstab_free (a leak
 *                        check under ASan/LSan)
 *   c_harness --bench N  runs N steps on a synthetic measurement sequence and prints
 *                        "ns_per_step X" (CLOCK_MONOTONIC) and "heap_bytes B": the heap cwstab_init
 *                        allocated (DAQP's workspace; glibc mallinfo2, 0 under ASan)
 */
#define _GNU_SOURCE
#include <malloc.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cwstab_controller.h"

static int run_stdin(cwstab_state_t *st) {
    double y;
    while (scanf("%lf", &y) == 1) {
        const cwstab_real_t tau = cwstab_step(st, (cwstab_real_t)y);
        printf("%.17g\n", (double)tau);
    }
    printf("fallbacks %lu\nrejected %lu\n", cwstab_qp_fallbacks(st), cwstab_rejected(st));
    return 0;
}

static int run_bench(cwstab_state_t *st, long n) {
    struct timespec t0, t1;
    unsigned long lcg = 12345UL;
    double sink = 0.0, ns;
    long k;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < n; ++k) {
        /* a slow roll excursion plus a little pseudo-random noise, rad */
        double y = 0.02 * (double)((k / 100) % 2 == 0 ? 1 : -1);
        lcg = lcg * 1103515245UL + 12345UL;
        y += 1e-3 * ((double)((lcg >> 16) & 0x7fff) / 32768.0 - 0.5);
        sink += (double)cwstab_step(st, (cwstab_real_t)y);
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    ns = (double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec);
    printf("ns_per_step %.1f\nchecksum %.6g\nfallbacks %lu\n", ns / (double)n, sink, cwstab_qp_fallbacks(st));
    return 0;
}

int main(int argc, char **argv) {
    static cwstab_state_t st;
    int rc;
    const size_t heap0 = mallinfo2().uordblks;
    size_t heap1;
    if (cwstab_init(&st) != 0) {
        fprintf(stderr, "c_harness: cwstab_init failed\n");
        return 3;
    }
    heap1 = mallinfo2().uordblks;
    if (argc == 2 && strcmp(argv[1], "--init-twice") == 0 && cwstab_init(&st) != 0) {
        fprintf(stderr, "c_harness: second cwstab_init failed\n");
        return 3;
    }
    if (argc == 3 && strcmp(argv[1], "--bench") == 0) {
        printf("heap_bytes %lu\n", (unsigned long)(heap1 - heap0));
        rc = run_bench(&st, atol(argv[2]));
    } else
        rc = run_stdin(&st);
    cwstab_free(&st);
    return rc;
}
