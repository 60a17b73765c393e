/* Test harness: replays the measured pose and speeds of a Python run through the exported
 * controller and writes its commands, so the test can compare them with Controller.step bit
 * for bit.  Usage: replay INPUT OUTPUT [REPEAT]
 *   INPUT:  n records of 6 doubles (t, x, y, theta, v, w), native byte order, converted to
 *           the controller's nftsm_real (float in a single-precision export)
 *   OUTPUT: n records of 2 nftsm_real (the commands), plus 1 int (singular flags seen)
 * With REPEAT > 0 it then times REPEAT more passes over the records and prints
 * "ns_per_step <value>" (uses clock_gettime; not built with -DNFTSM_NO_CLOCK).  It always prints "stack_bytes <n>":
 * the stack one step used, measured by painting the stack below the caller and counting the
 * bytes the step overwrote (libm's frames included). */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "nftsm_controller.h"

static nftsm_controller_storage storage;

#define PAINTED 65536
/* Painting and scanning run at the same depth as the measured call, so their arrays cover the
 * stack the call will use. Reading the painted bytes back is deliberate. */
static __attribute__((noinline)) void paint(void) {
    volatile unsigned char area[PAINTED];
    for (size_t i = 0; i < PAINTED; i++) area[i] = 0xA5;
}
static __attribute__((noinline)) size_t untouched(void) {
    volatile unsigned char area[PAINTED];
    size_t i = 0;
    while (i < PAINTED && area[i] == 0xA5) i++;
    return i;
}
static __attribute__((noinline)) void one_step(nftsm_controller *c, const nftsm_real *r, nftsm_real *command) {
    nftsm_controller_step(c, r[0], r + 1, r + 4, command);
}

int main(int argc, char **argv) {
    if (argc < 3) { fprintf(stderr, "usage: replay INPUT OUTPUT [REPEAT]\n"); return 2; }
    FILE *in = fopen(argv[1], "rb");
    if (!in) { perror(argv[1]); return 2; }
    fseek(in, 0, SEEK_END);
    long bytes = ftell(in);
    fseek(in, 0, SEEK_SET);
    size_t n = (size_t)bytes / (6 * sizeof(double));
    double *raw = malloc(n * 6 * sizeof(double));
    nftsm_real *records = malloc(n * 6 * sizeof(nftsm_real));
    nftsm_real *commands = malloc(n * 2 * sizeof(nftsm_real));
    if (!raw || !records || !commands || fread(raw, sizeof(double), n * 6, in) != n * 6) { fprintf(stderr, "bad input\n"); return 2; }
    fclose(in);
    for (size_t i = 0; i < n * 6; i++) records[i] = (nftsm_real)raw[i];
    free(raw);
    if (nftsm_controller_size() != NFTSM_CONTROLLER_SIZE) { fprintf(stderr, "size mismatch\n"); return 3; }
    nftsm_controller *c = (nftsm_controller *)&storage;
    nftsm_controller_init(c);
    int singular = 0;
    for (size_t k = 0; k < n; k++) {
        const nftsm_real *r = records + 6 * k;
        nftsm_controller_step(c, r[0], r + 1, r + 4, commands + 2 * k);
        singular += nftsm_controller_singular(c) != 0;
    }
    {   /* stack of one step (after the first, so every branch of the loop has run once) */
        nftsm_real command[2];
        paint();
        size_t before = untouched();
        paint();
        one_step(c, records + 6 * (n > 1 ? 1 : 0), command);
        size_t after = untouched();
        printf("stack_bytes %lu\n", (unsigned long)(before - after));
    }
    FILE *out = fopen(argv[2], "wb");
    if (!out) { perror(argv[2]); return 2; }
    fwrite(commands, sizeof(nftsm_real), n * 2, out);
    fwrite(&singular, sizeof(int), 1, out);
    fclose(out);
    long repeat = argc > 3 ? atol(argv[3]) : 0;
#ifndef NFTSM_NO_CLOCK
    if (repeat > 0) {
        nftsm_real sink = 0, command[2];
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (long j = 0; j < repeat; j++) {
            nftsm_controller_init(c);
            for (size_t k = 0; k < n; k++) {
                const nftsm_real *r = records + 6 * k;
                nftsm_controller_step(c, r[0], r + 1, r + 4, command);
                sink += command[0];
            }
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        double ns = ((double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec)) / ((double)repeat * (double)n);
        printf("ns_per_step %.3f\n", ns);
        if (sink == (nftsm_real)12345.678) printf(" ");  /* keep the loop */
    }
#endif
    free(records);
    free(commands);
    return 0;
}
