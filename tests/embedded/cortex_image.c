/* Test image for Cortex-M: the exported controller linked with newlib (libc, libm) into an
 * executable, to show that nothing is left unresolved.  Ten samples of a robot standing at
 * the origin; the commands go to a volatile buffer so the calls are kept. */
#include "nftsm_controller.h"

static nftsm_controller_storage storage;
volatile nftsm_real commands[20];

int main(void) {
    nftsm_controller *c = (nftsm_controller *)&storage;
    nftsm_real pose[3] = {0, 0, 0}, speeds[2] = {0, 0}, command[2];
    if (nftsm_controller_size() != NFTSM_CONTROLLER_SIZE) return 1;
    nftsm_controller_init(c);
    for (int k = 0; k < 10; k++) {
        nftsm_controller_step(c, k * NFTSM_SAMPLE_TIME, pose, speeds, command);
        commands[2 * k] = command[0];
        commands[2 * k + 1] = command[1];
    }
    return nftsm_controller_singular(c);
}
