/* Reset handler for both Cortex-M4F boards: copy .data, zero .bss, enable the FPU, run main.
 * The vector table itself is board-specific (boards/<target>/vectors.c). */
#include <stdint.h>

#include "cortex_m.h"
#include "rip_hal.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss;
extern int main(void);
/* What happens when main returns: firmware never does; test images exit through semihosting. */
void rip_after_main(int status);
extern void (*__init_array_start[])(void);
extern void (*__init_array_end[])(void);

void Reset_Handler(void)
{
    uint32_t *source = &_sidata;
    for (uint32_t *target = &_sdata; target < &_edata;) {
        *target++ = *source++;
    }
    for (uint32_t *target = &_sbss; target < &_ebss;) {
        *target++ = 0;
    }
    /* Full access to CP10 and CP11 before the first float instruction (-mfloat-abi=hard). */
    SCB_CPACR |= (0xFu << 20);
    __asm volatile("dsb\n\tisb");
    for (void (**constructor)(void) = __init_array_start; constructor < __init_array_end; ++constructor) {
        (*constructor)();
    }
    rip_after_main(main());
}

/* A fault may come from a stack overflow or a corrupted stack pointer, so the handler takes the top of
 * the stack afresh before it calls C, and touches no state but the bridge's registers. It then spins with
 * interrupts off: on the STM32 the watchdog resets the MCU, which boots into FAULT. */
__attribute__((naked)) void Default_Handler(void)
{
    __asm volatile("cpsid i\n\t"
                   "ldr r0, =_estack\n\t"
                   "mov sp, r0\n\t"
                   "bl hal_bridge_off\n\t"
                   "1: b 1b\n\t"
                   ".ltorg");
}

/* Images without a time base (the unit tests) keep SysTick on the default handler. */
void SysTick_Handler(void) __attribute__((weak, alias("Default_Handler")));

static void halt(int status)
{
    (void)status;
    for (;;) {
    }
}
void rip_after_main(int status) __attribute__((weak, alias("halt")));
