/* examples/embedded/robot_loop.c - two robots, each closed by its own exported nftsm controller.
 *
 * Export the controller, then build and run (from this folder):
 *   nftsm export-controller paper-sine --target host --out build
 *   gcc -O2 -Ibuild robot_loop.c build/nftsm_controller.o -lm -o robot_loop && ./robot_loop
 * (add --precision single to the export for a float controller: the same program builds, with
 * nftsm_real = float)
 *
 * The "robots" stand in for your hardware: the paper's differential-drive model (eq (4) and
 * the speed dynamics v' = (tau1 + tau2) / (m r), w' = R (tau1 - tau2) / (I r), with the
 * paper-sine robot's R = 2, r = 1, m = 1, I = 1), integrated with small Euler steps between
 * samples. On a real robot, read the pose and speeds from your estimator and send the
 * torques to your motor drivers instead. Every NFTSM_SAMPLE_TIME seconds the loop reads the
 * pose and speeds, calls nftsm_controller_step and holds the torques until the next sample.
 * Two controllers run side by side: all their state is in their own storage.
 */
#include <math.h>
#include <stdio.h>

#include "nftsm_controller.h"

#define DURATION 20.0 /* s */
#define SUBSTEPS 10   /* Euler steps of the stand-in robot per sample */

typedef struct { double x, y, theta, v, w; } robot;

static void robot_advance(robot *r, const nftsm_real tau[2], double dt) {
    const double R = 2.0, radius = 1.0, m = 1.0, I = 1.0;
    for (int i = 0; i < SUBSTEPS; i++) {
        double h = dt / SUBSTEPS;
        double x = r->x, y = r->y, theta = r->theta, v = r->v, w = r->w;
        r->x = x + h * v * cos(theta);
        r->y = y + h * v * sin(theta);
        r->theta = theta + h * w;
        r->v = v + h * (tau[0] + tau[1]) / (m * radius);
        r->w = w + h * R * (tau[0] - tau[1]) / (I * radius);
    }
}

int main(void) {
    static nftsm_controller_storage storage[2]; /* 8-byte aligned, NFTSM_CONTROLLER_SIZE each */
    nftsm_controller *controller[2] = {(nftsm_controller *)&storage[0], (nftsm_controller *)&storage[1]};
    robot robots[2] = {{-0.1, 0.1, 0.7, 1.3, 0.1}, {0.2, -0.2, 1.0, 1.0, 0.0}};
    long samples = lround(DURATION / NFTSM_SAMPLE_TIME);
    double worst_late[2] = {0.0, 0.0};
    for (int i = 0; i < 2; i++) nftsm_controller_init(controller[i]);
    for (long k = 0; k < samples; k++) {
        double t = k * NFTSM_SAMPLE_TIME;
        for (int i = 0; i < 2; i++) {
            robot *r = &robots[i];
            nftsm_real pose[3] = {r->x, r->y, r->theta}, speeds[2] = {r->v, r->w}, tau[2];  /* float in a single-precision export */
            nftsm_controller_step(controller[i], t, pose, speeds, tau);
            if (nftsm_controller_singular(controller[i])) {
                fprintf(stderr, "robot %d: the law met its singularity at t = %g s\n", i, t);
                return 1;
            }
            robot_advance(r, tau, NFTSM_SAMPLE_TIME);
            double t_next = t + NFTSM_SAMPLE_TIME; /* the reference of paper-sine: x_r = t, y_r = sin t */
            double error = hypot(r->x - t_next, r->y - sin(t_next));
            if (t_next > DURATION - 10.0 && error > worst_late[i]) worst_late[i] = error;
        }
    }
    printf("%ld samples at %g Hz, controller memory %u bytes each\n", samples, 1.0 / NFTSM_SAMPLE_TIME,
           (unsigned)nftsm_controller_size());
    for (int i = 0; i < 2; i++)
        printf("robot %d: max position error over the last 10 s: %.3e m\n", i, worst_late[i]);
    return 0;
}
