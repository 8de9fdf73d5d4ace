/* The STM32F446 registers this board layer uses, from the reference manual RM0390 (addresses and bit
 * positions written here; no vendor header). */
#ifndef RIP_STM32F446_H
#define RIP_STM32F446_H

#include "cortex_m.h"

#define RCC_BASE 0x40023800u
#define RCC_CR RIP_REG32(RCC_BASE + 0x00u)
#define RCC_PLLCFGR RIP_REG32(RCC_BASE + 0x04u)
#define RCC_CFGR RIP_REG32(RCC_BASE + 0x08u)
#define RCC_AHB1ENR RIP_REG32(RCC_BASE + 0x30u)
#define RCC_APB1ENR RIP_REG32(RCC_BASE + 0x40u)
#define RCC_APB2ENR RIP_REG32(RCC_BASE + 0x44u)
#define RCC_CSR RIP_REG32(RCC_BASE + 0x74u)
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)
#define RCC_CSR_LSION (1u << 0)
#define RCC_CSR_LSIRDY (1u << 1)
#define RCC_CSR_RMVF (1u << 24)
#define RCC_CSR_PORRSTF (1u << 27)
#define RCC_CSR_IWDGRSTF (1u << 29)

#define FLASH_ACR RIP_REG32(0x40023C00u)
#define PWR_CR RIP_REG32(0x40007000u)

#define GPIOA_BASE 0x40020000u
#define GPIOB_BASE 0x40020400u
#define GPIO_MODER(port) RIP_REG32((port) + 0x00u)
#define GPIO_OSPEEDR(port) RIP_REG32((port) + 0x08u)
#define GPIO_PUPDR(port) RIP_REG32((port) + 0x0Cu)
#define GPIO_BSRR(port) RIP_REG32((port) + 0x18u)
#define GPIO_AFRL(port) RIP_REG32((port) + 0x20u)
#define GPIO_AFRH(port) RIP_REG32((port) + 0x24u)

#define TIM1_BASE 0x40010000u
#define TIM2_BASE 0x40000000u
#define TIM3_BASE 0x40000400u
#define TIM5_BASE 0x40000C00u
#define TIM6_BASE 0x40001000u
#define TIM_CR1(t) RIP_REG32((t) + 0x00u)
#define TIM_SMCR(t) RIP_REG32((t) + 0x08u)
#define TIM_DIER(t) RIP_REG32((t) + 0x0Cu)
#define TIM_SR(t) RIP_REG32((t) + 0x10u)
#define TIM_EGR(t) RIP_REG32((t) + 0x14u)
#define TIM_CCMR1(t) RIP_REG32((t) + 0x18u)
#define TIM_CCER(t) RIP_REG32((t) + 0x20u)
#define TIM_CNT(t) RIP_REG32((t) + 0x24u)
#define TIM_PSC(t) RIP_REG32((t) + 0x28u)
#define TIM_ARR(t) RIP_REG32((t) + 0x2Cu)
#define TIM_CCR1(t) RIP_REG32((t) + 0x34u)
#define TIM_BDTR(t) RIP_REG32((t) + 0x44u)
#define TIM_CR1_CEN (1u << 0)
#define TIM_CR1_ARPE (1u << 7)
#define TIM_SR_UIF (1u << 0)
#define TIM_EGR_UG (1u << 0)
#define TIM_BDTR_OSSI (1u << 10) /* MOE = 0 drives the outputs to their idle level (OISx = 0: low) */
#define TIM_BDTR_OSSR (1u << 11)
#define TIM_BDTR_MOE (1u << 15)

#define USART2_BASE 0x40004400u
#define USART_SR(u) RIP_REG32((u) + 0x00u)
#define USART_DR(u) RIP_REG32((u) + 0x04u)
#define USART_BRR(u) RIP_REG32((u) + 0x08u)
#define USART_CR1(u) RIP_REG32((u) + 0x0Cu)
#define USART_SR_ORE (1u << 3)
#define USART_SR_RXNE (1u << 5)
#define USART_SR_TXE (1u << 7)
#define USART_CR1_RE (1u << 2)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_TXEIE (1u << 7)
#define USART_CR1_UE (1u << 13)

#define IWDG_KR RIP_REG32(0x40003000u)
#define IWDG_PR RIP_REG32(0x40003004u)
#define IWDG_RLR RIP_REG32(0x40003008u)
#define IWDG_SR RIP_REG32(0x4000300Cu) /* PVU, RVU: prescaler / reload update still in progress */

/* Debug MCU: peripherals that stop while the core is halted (RM0390 33.16.4). A stopped TIM1 also disables
 * its outputs, as if MOE were cleared. */
#define DBGMCU_APB2_FZ RIP_REG32(0xE004200Cu)
#define DBGMCU_APB2_FZ_TIM1_STOP (1u << 0)

#define IRQ_USART2 38u
#define IRQ_TIM6_DAC 54u

#endif
