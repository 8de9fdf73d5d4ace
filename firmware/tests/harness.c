/* Runs core functions on vectors from the Python tests, on the host or on QEMU (files via semihosting).
 * Reads harness_input.bin from the working directory, writes harness_output.bin:
 *   mode 1 (sensor chain): int32 [N, 2] encoder counts -> float32 [N, 7] observations (u_prev = 0) of the
 *          velocity filter started at rest, as the firmware computes them each period;
 *   mode 2 (policy): float32 [N, 7] observations -> float32 [N] rip_policy_act actions.
 * Input header: uint32 mode, uint32 N (little-endian, as both targets are). */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "rip_control.h"
#include "rip_policy.h"

enum { MODE_SENSOR_CHAIN = 1, MODE_POLICY = 2 };

static int fail(const char *message)
{
    printf("harness: %s\n", message);
    return 1;
}

int main(void)
{
    FILE *input = fopen("harness_input.bin", "rb");
    if (!input) {
        return fail("cannot open harness_input.bin");
    }
    uint32_t header[2];
    if (fread(header, sizeof(uint32_t), 2, input) != 2) {
        return fail("short header");
    }
    FILE *output = fopen("harness_output.bin", "wb");
    if (!output) {
        return fail("cannot open harness_output.bin");
    }
    uint32_t count = header[1];
    if (header[0] == MODE_SENSOR_CHAIN) {
        rip_velocity_filter filter;
        rip_filter_reset(&filter);
        for (uint32_t i = 0; i < count; ++i) {
            int32_t counts[2];
            if (fread(counts, sizeof(int32_t), 2, input) != 2) {
                return fail("short sensor input");
            }
            float angle[2] = {rip_angle_from_count(counts[0]), rip_angle_from_count(counts[1])};
            float observation[RIP_OBSERVATION_DIM];
            rip_filter_update(&filter, angle);
            rip_build_observation(angle, filter.velocity, 0.0f, observation);
            fwrite(observation, sizeof(float), RIP_OBSERVATION_DIM, output);
        }
    } else if (header[0] == MODE_POLICY) {
        for (uint32_t i = 0; i < count; ++i) {
            float observation[RIP_POLICY_OBS_DIM];
            if (fread(observation, sizeof(float), RIP_POLICY_OBS_DIM, input) != RIP_POLICY_OBS_DIM) {
                return fail("short observation input");
            }
            float action = rip_policy_act(observation);
            fwrite(&action, sizeof(float), 1, output);
        }
    } else {
        return fail("unknown mode");
    }
    fclose(input);
    fclose(output);
    printf("harness: mode %u, %u vectors\n", (unsigned)header[0], (unsigned)count);
    return 0;
}
