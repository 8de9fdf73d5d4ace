/* The 16 ARMv7-M core exception entries; boards append their interrupt vectors. */
#ifndef RIP_VECTORS_CORE_H
#define RIP_VECTORS_CORE_H

#include <stdint.h>

extern uint32_t _estack;
void Reset_Handler(void);
/* Every fault, NMI and unused interrupt: bridge off at the pin (hal_bridge_off), then wait for the
 * watchdog (boards/common/startup.c). */
void Default_Handler(void);
void SysTick_Handler(void);

#define RIP_CORE_VECTORS                                                                              \
    (void (*)(void))(&_estack), Reset_Handler, Default_Handler /* NMI */, Default_Handler /* HardFault */, \
        Default_Handler /* MemManage */, Default_Handler /* BusFault */, Default_Handler /* UsageFault */,  \
        0, 0, 0, 0, Default_Handler /* SVCall */, Default_Handler /* DebugMon */, 0,                        \
        Default_Handler /* PendSV */, SysTick_Handler

#endif
