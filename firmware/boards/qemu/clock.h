/* The QEMU board's microsecond clock: the MPS2 FPGAIO free-running COUNTER, prescaled to 1 MHz. */
#ifndef RIP_QEMU_CLOCK_H
#define RIP_QEMU_CLOCK_H

#define QEMU_FPGA_CLOCK_HZ 25000000u /* the MPS2 FPGA clock that SysTick and the FPGAIO prescaler count */

/* Start the clock at 0 us; hal_time_us() (rip_hal.h) reads it. */
void qemu_clock_start(void);

#endif
