/* hal_time_us on QEMU's mps2-an386 from one 32-bit hardware counter, with no interrupt involved.
 *
 * A clock composed of SysTick's 24-bit down counter and a millisecond count kept by its interrupt steps
 * back 1 ms at every wrap under QEMU: its SysTick model runs the interrupt while SYST_CVR still reads 0
 * and reloads the counter only afterwards, and a control step straddling that moment measured a huge
 * time and latched DEADLINE (one HIL episode in a few dozen). firmware/tests/test_qemu_clock.c checks this clock across SysTick wraps. The FPGAIO COUNTER
 * increments once per PRESCALE+1 FPGA clocks; at 1 MHz it wraps at 2^32 us, as the HAL contract asks. */
#include <stdint.h>

#include "clock.h"
#include "cortex_m.h"
#include "rip_hal.h"

#define FPGAIO_COUNTER RIP_REG32(0x40028018u)
#define FPGAIO_PRESCALE RIP_REG32(0x4002801Cu)

void qemu_clock_start(void)
{
    FPGAIO_PRESCALE = QEMU_FPGA_CLOCK_HZ / 1000000u - 1u;
    FPGAIO_COUNTER = 0;
}

uint32_t hal_time_us(void) { return FPGAIO_COUNTER; }
