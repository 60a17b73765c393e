/* Test harness: replays the raw measurements of a sensed Python run through the exported
 * controller's nftsm_controller_step_measured and writes its commands and statuses, so the test
 * can compare them with Controller.step_measured bit for bit.  Usage: replay_measured INPUT OUTPUT
 *   INPUT:  n records of 1 + NFTSM_RAW_SIZE doubles (t, then the raw measurement, NaN where
 *           absent), native byte order
 *   OUTPUT: n records of 2 doubles (the commands; NaN where the status was not 0), then n ints
 *           (the statuses) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "nftsm_controller.h"

static nftsm_controller_storage storage;

int main(int argc, char **argv) {
    if (argc < 3) { fprintf(stderr, "usage: replay_measured INPUT OUTPUT\n"); return 2; }
    FILE *in = fopen(argv[1], "rb");
    if (!in) { perror(argv[1]); return 2; }
    fseek(in, 0, SEEK_END);
    long bytes = ftell(in);
    fseek(in, 0, SEEK_SET);
    const size_t width = 1 + NFTSM_RAW_SIZE;
    size_t n = (size_t)bytes / (width * sizeof(double));
    double *records = malloc(n * width * sizeof(double));
    double *commands = malloc(n * 2 * sizeof(double));
    int *statuses = malloc(n * sizeof(int));
    if (!records || !commands || !statuses || fread(records, sizeof(double), n * width, in) != n * width) {
        fprintf(stderr, "bad input\n");
        return 2;
    }
    fclose(in);
    if (nftsm_controller_size() != NFTSM_CONTROLLER_SIZE) { fprintf(stderr, "size mismatch\n"); return 3; }
    nftsm_controller *c = (nftsm_controller *)&storage;
    nftsm_controller_init(c);
    for (size_t k = 0; k < n; k++) {
        const double *r = records + width * k;
        commands[2 * k] = commands[2 * k + 1] = NAN;
        statuses[k] = nftsm_controller_step_measured(c, r[0], r + 1, commands + 2 * k);
    }
    FILE *out = fopen(argv[2], "wb");
    if (!out) { perror(argv[2]); return 2; }
    fwrite(commands, sizeof(double), n * 2, out);
    fwrite(statuses, sizeof(int), n, out);
    fclose(out);
    return 0;
}
