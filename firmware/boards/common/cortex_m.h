/* Cortex-M4 core registers shared by the boards (ARMv7-M Architecture Reference Manual, B3). */
#ifndef RIP_CORTEX_M_H
#define RIP_CORTEX_M_H

#include <stdint.h>

#define RIP_REG32(address) (*(volatile uint32_t *)(address))

#define SYST_CSR RIP_REG32(0xE000E010u) /* SysTick control: ENABLE bit0, TICKINT bit1, CLKSOURCE bit2 */
#define SYST_RVR RIP_REG32(0xE000E014u)
#define SYST_CVR RIP_REG32(0xE000E018u)
#define SCB_CPACR RIP_REG32(0xE000ED88u) /* CP10/CP11 access: the FPU */
#define SCB_AIRCR RIP_REG32(0xE000ED0Cu)
#define NVIC_ISER(n) RIP_REG32(0xE000E100u + 4u * (n))
#define NVIC_ISPR(n) RIP_REG32(0xE000E200u + 4u * (n))
#define NVIC_IPR_BYTE(irq) (*(volatile uint8_t *)(0xE000E400u + (irq)))
#define MPU_CTRL RIP_REG32(0xE000ED94u)
#define MPU_RNR RIP_REG32(0xE000ED98u)
#define MPU_RBAR RIP_REG32(0xE000ED9Cu)
#define MPU_RASR RIP_REG32(0xE000EDA0u)
#define DWT_CTRL RIP_REG32(0xE0001000u)
#define DWT_CYCCNT RIP_REG32(0xE0001004u)
#define DEMCR RIP_REG32(0xE000EDFCu)

/* Interrupts off, returning the previous PRIMASK: nests inside a caller's own critical section. */
static inline uint32_t rip_irq_save(void)
{
    uint32_t primask;
    __asm volatile("mrs %0, primask\n\tcpsid i" : "=r"(primask)::"memory");
    return primask;
}
static inline void rip_irq_restore(uint32_t primask) { __asm volatile("msr primask, %0" ::"r"(primask) : "memory"); }
/* Mask the interrupts of priority `priority` and lower (numerically >= it); 0 unmasks all. Those of
 * higher priority (the UART's receive) keep running. */
static inline void rip_set_basepri(uint32_t priority) { __asm volatile("msr basepri, %0" ::"r"(priority) : "memory"); }

/* The stack sits right above .bss: without a guard an overflow silently overwrites the app's state. The
 * lowest 32 bytes of the stack become a no-access MPU region, so an overflow faults (into the fault
 * handler, which takes a fresh stack and turns the bridge off); everything else keeps the default map. */
static inline void rip_stack_guard_init(void)
{
    extern uint32_t _sstack;
    MPU_RNR = 0;
    MPU_RBAR = (uint32_t)&_sstack;
    MPU_RASR = (1u << 28) | (4u << 1) | 1u; /* XN, AP no access, 2^(4+1) = 32 bytes, enabled */
    MPU_CTRL = (1u << 2) | 1u;              /* PRIVDEFENA: the default map elsewhere; MPU on */
    __asm volatile("dsb\n\tisb" ::: "memory");
}

#endif
