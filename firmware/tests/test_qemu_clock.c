/* The QEMU board's hal_time_us is monotonic and counts microseconds: read back to back across a few
 * hundred SysTick wraps (where the old SysTick-composed clock stepped back by 1 ms), it never decreases,
 * and it advances 1000 us per SysTick millisecond. */
#include <stdint.h>
#include <stdio.h>

#include "clock.h"
#include "cortex_m.h"
#include "rip_hal.h"

#define WRAPS 300u

static volatile uint32_t systick_ms;
static volatile uint32_t clock_at_tick_us[WRAPS + 1u];

/* No board here: the fault handlers (boards/common/startup.c) have no bridge to turn off. */
void hal_bridge_off(void) {}

void SysTick_Handler(void)
{
    uint32_t ms = systick_ms;
    if (ms <= WRAPS) {
        clock_at_tick_us[ms] = hal_time_us();
    }
    systick_ms = ms + 1u;
}

int main(void)
{
    qemu_clock_start();
    SYST_RVR = QEMU_FPGA_CLOCK_HZ / 1000u - 1u;
    SYST_CVR = 0;
    SYST_CSR = 7u;
    uint32_t reads = 0, backsteps = 0, largest_step_us = 0;
    uint32_t previous = hal_time_us();
    while (systick_ms <= WRAPS) {
        uint32_t now = hal_time_us();
        if ((int32_t)(now - previous) < 0) {
            backsteps++;
        } else if (now - previous > largest_step_us) {
            largest_step_us = now - previous;
        }
        previous = now;
        reads++;
    }
    uint32_t worst_tick_error_us = 0;
    for (uint32_t ms = 1; ms <= WRAPS; ++ms) {
        int32_t error = (int32_t)(clock_at_tick_us[ms] - clock_at_tick_us[ms - 1u]) - 1000;
        uint32_t magnitude = (uint32_t)(error < 0 ? -error : error);
        if (magnitude > worst_tick_error_us) {
            worst_tick_error_us = magnitude;
        }
    }
    int failures = (backsteps != 0) + (largest_step_us > 10u) + (worst_tick_error_us > 2u) + (reads < WRAPS * 100u);
    printf("qemu clock: %lu reads over %u SysTick ms, %lu backsteps, largest step %lu us, "
           "worst per-ms error %lu us, %d failures\n",
           (unsigned long)reads, WRAPS, (unsigned long)backsteps, (unsigned long)largest_step_us,
           (unsigned long)worst_tick_error_us, failures);
    return failures;
}
