/* NUCLEO-F446RE board layer: 84 MHz from the HSI PLL; TIM2 (PA0/PA1) and TIM3 (PA6/PA7) in quadrature
 * encoder mode for the arm and the pendulum; TIM1 CH1 (PA8) 20 kHz PWM into an H-bridge with direction
 * inputs INA (PB4) and INB (PB5); USART2 (PA2/PA3, the ST-LINK virtual COM port /dev/ttyACM0) at 115200;
 * TIM6 interrupts at 1/Ts and runs the control step; TIM5 counts microseconds; the independent watchdog
 * resets the MCU when the control loop stops, and the firmware then boots into FAULT.
 * At power-on the arm must be centred and the pendulum hanging: the encoders count from there. */
#include <stdint.h>

#include "rip_app.h"
#include "rip_hal.h"
#include "stm32f446.h"
#include "vectors_core.h"

#define CPU_HZ 84000000u
#define APB1_HZ (CPU_HZ / 2u)
#define TIMER_HZ CPU_HZ /* APB1 and APB2 timers both run at 84 MHz */
#define PWM_HZ 20000u
#define PWM_MAX_COMPARE (TIMER_HZ / PWM_HZ)
#define BAUDRATE 115200u
#define LINK_TIMEOUT_US 100000u /* supervised mode: 20 periods without a frame from the host */
#define WATCHDOG_RELOAD 160u    /* LSI 32 kHz / 4 = 8 kHz: 20 ms, four control periods */
#define SUPPLY_VOLTAGE RIP_MAX_VOLTAGE_V /* H-bridge supply; set it if it is above motor.max_voltage */
#define RING_SIZE 256u

typedef struct {
    volatile uint8_t data[RING_SIZE];
    volatile uint16_t head;
    volatile uint16_t tail;
} ring;

static ring tx_ring, rx_ring;
static rip_app app;
static volatile uint32_t control_steps;
static uint16_t pendulum_raw;
static int32_t pendulum_count;

static int ring_put(ring *buffer, uint8_t byte)
{
    uint16_t next = (uint16_t)((buffer->head + 1u) % RING_SIZE);
    if (next == buffer->tail) {
        return 0;
    }
    buffer->data[buffer->head] = byte;
    buffer->head = next;
    return 1;
}

static int ring_get(ring *buffer, uint8_t *byte)
{
    if (buffer->tail == buffer->head) {
        return 0;
    }
    *byte = buffer->data[buffer->tail];
    buffer->tail = (uint16_t)((buffer->tail + 1u) % RING_SIZE);
    return 1;
}

uint32_t hal_time_us(void) { return TIM_CNT(TIM5_BASE); }

void hal_uart_write(const uint8_t *data, size_t length)
{
    /* Called from the control interrupt and from the main loop: the ring is filled with interrupts off.
     * A full ring drops the rest of the frame; the host counts it as truncated. */
    rip_disable_irq();
    for (size_t i = 0; i < length && ring_put(&tx_ring, data[i]); ++i) {
    }
    USART_CR1(USART2_BASE) |= USART_CR1_TXEIE;
    rip_enable_irq();
}

void hal_motor_apply(rip_pwm pwm)
{
    static int8_t direction;
    if (pwm.direction != direction) {
        /* Change direction with the bridge off, so it never drives both ways. */
        TIM_CCR1(TIM1_BASE) = 0;
        GPIO_BSRR(GPIOB_BASE) = (1u << (4 + 16)) | (1u << (5 + 16));
        if (pwm.direction > 0) {
            GPIO_BSRR(GPIOB_BASE) = 1u << 4;
        } else if (pwm.direction < 0) {
            GPIO_BSRR(GPIOB_BASE) = 1u << 5;
        }
        direction = pwm.direction;
    }
    TIM_CCR1(TIM1_BASE) = pwm.direction ? pwm.compare : 0u;
}

int32_t hal_encoder_arm(void) { return (int32_t)TIM_CNT(TIM2_BASE); }

int32_t hal_encoder_pendulum(void)
{
    /* TIM3 is 16 bits: extend it by the signed difference since the last reading (read every period). */
    uint16_t raw = (uint16_t)TIM_CNT(TIM3_BASE);
    pendulum_count += (int16_t)(raw - pendulum_raw);
    pendulum_raw = raw;
    /* Hanging at power-on is phi = pi: half a revolution from upright. */
    return pendulum_count + (int32_t)(RIP_COUNTS_PER_REVOLUTION / 2u);
}

void hal_watchdog_kick(void) { IWDG_KR = 0xAAAAu; }

void TIM6_DAC_IRQHandler(void)
{
    TIM_SR(TIM6_BASE) = ~TIM_SR_UIF;
    if (app.mode != RIP_MODE_HIL) {
        rip_app_control_step(&app, hal_encoder_arm(), hal_encoder_pendulum());
        control_steps++;
    }
    if (TIM_SR(TIM6_BASE) & TIM_SR_UIF) {
        /* The next period started before this step finished. */
        rip_app_raise(&app, RIP_FAULT_DEADLINE);
    }
}

void USART2_IRQHandler(void)
{
    uint32_t status = USART_SR(USART2_BASE);
    if (status & (USART_SR_RXNE | USART_SR_ORE)) {
        ring_put(&rx_ring, (uint8_t)USART_DR(USART2_BASE)); /* reading DR also clears an overrun */
    }
    if ((status & USART_SR_TXE) && (USART_CR1(USART2_BASE) & USART_CR1_TXEIE)) {
        uint8_t byte;
        if (ring_get(&tx_ring, &byte)) {
            USART_DR(USART2_BASE) = byte;
        } else {
            USART_CR1(USART2_BASE) &= ~USART_CR1_TXEIE;
        }
    }
}

static void clock_init(void)
{
    RCC_APB1ENR |= 1u << 28; /* PWR */
    PWR_CR |= 3u << 14;      /* voltage scale 1 */
    FLASH_ACR = (1u << 8) | (1u << 9) | (1u << 10) | 2u; /* prefetch, caches, 2 wait states at 84 MHz */
    /* HSI 16 MHz / M 16 * N 336 / P 4 = 84 MHz; Q 7 = 48 MHz; R 2 (unused, but 0 is not a legal divider). */
    RCC_PLLCFGR = 16u | (336u << 6) | (1u << 16) | (0u << 22) | (7u << 24) | (2u << 28);
    RCC_CR |= RCC_CR_PLLON;
    while (!(RCC_CR & RCC_CR_PLLRDY)) {
    }
    RCC_CFGR = (4u << 10) | 2u; /* APB1 = HCLK / 2, APB2 = HCLK, system clock = PLL */
    while (((RCC_CFGR >> 2) & 3u) != 2u) {
    }
}

static void pin_alternate(uint32_t port, unsigned pin, unsigned function)
{
    GPIO_MODER(port) = (GPIO_MODER(port) & ~(3u << (2 * pin))) | (2u << (2 * pin));
    GPIO_OSPEEDR(port) |= 2u << (2 * pin);
    if (pin < 8) {
        GPIO_AFRL(port) = (GPIO_AFRL(port) & ~(0xFu << (4 * pin))) | (function << (4 * pin));
    } else {
        GPIO_AFRH(port) = (GPIO_AFRH(port) & ~(0xFu << (4 * (pin - 8)))) | (function << (4 * (pin - 8)));
    }
}

static void encoder_init(uint32_t timer, uint32_t top)
{
    TIM_SMCR(timer) = 3u;                          /* encoder mode 3: both edges of TI1 and TI2 */
    TIM_CCMR1(timer) = 1u | (3u << 4) | (1u << 8) | (3u << 12); /* CC1S = CC2S = input, filter 3 */
    TIM_CCER(timer) = 0;
    TIM_ARR(timer) = top;
    TIM_CNT(timer) = 0;
    TIM_CR1(timer) = TIM_CR1_CEN;
}

static void peripherals_init(void)
{
    RCC_AHB1ENR |= 3u;                                          /* GPIOA, GPIOB */
    RCC_APB1ENR |= (1u << 0) | (1u << 1) | (1u << 3) | (1u << 4) | (1u << 17); /* TIM2, 3, 5, 6, USART2 */
    RCC_APB2ENR |= 1u << 0;                                     /* TIM1 */

    pin_alternate(GPIOA_BASE, 0, 1); /* TIM2_CH1 */
    pin_alternate(GPIOA_BASE, 1, 1); /* TIM2_CH2 */
    pin_alternate(GPIOA_BASE, 6, 2); /* TIM3_CH1 */
    pin_alternate(GPIOA_BASE, 7, 2); /* TIM3_CH2 */
    GPIO_PUPDR(GPIOA_BASE) |= (1u << 0) | (1u << 2) | (1u << 12) | (1u << 14); /* encoder pull-ups */
    encoder_init(TIM2_BASE, 0xFFFFFFFFu);
    encoder_init(TIM3_BASE, 0xFFFFu);

    GPIO_BSRR(GPIOB_BASE) = (1u << (4 + 16)) | (1u << (5 + 16));
    GPIO_MODER(GPIOB_BASE) = (GPIO_MODER(GPIOB_BASE) & ~(0xFu << 8)) | (5u << 8); /* PB4, PB5 outputs */
    pin_alternate(GPIOA_BASE, 8, 1); /* TIM1_CH1 */
    TIM_PSC(TIM1_BASE) = 0;
    TIM_ARR(TIM1_BASE) = PWM_MAX_COMPARE - 1u;
    TIM_CCR1(TIM1_BASE) = 0;
    TIM_CCMR1(TIM1_BASE) = (6u << 4) | (1u << 3); /* PWM mode 1, preload */
    TIM_CCER(TIM1_BASE) = 1u;                     /* CC1E */
    TIM_BDTR(TIM1_BASE) = 1u << 15;               /* MOE: advanced timer outputs on */
    TIM_EGR(TIM1_BASE) = 1u;
    TIM_CR1(TIM1_BASE) = TIM_CR1_ARPE | TIM_CR1_CEN;

    TIM_PSC(TIM5_BASE) = TIMER_HZ / 1000000u - 1u; /* 1 MHz: microseconds */
    TIM_ARR(TIM5_BASE) = 0xFFFFFFFFu;
    TIM_EGR(TIM5_BASE) = 1u;
    TIM_CR1(TIM5_BASE) = TIM_CR1_CEN;

    pin_alternate(GPIOA_BASE, 2, 7); /* USART2_TX */
    pin_alternate(GPIOA_BASE, 3, 7); /* USART2_RX */
    USART_BRR(USART2_BASE) = (APB1_HZ + BAUDRATE / 2u) / BAUDRATE;
    USART_CR1(USART2_BASE) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_ISER(IRQ_USART2 / 32u) = 1u << (IRQ_USART2 % 32u);

    TIM_PSC(TIM6_BASE) = TIMER_HZ / 1000000u - 1u;
    TIM_ARR(TIM6_BASE) = RIP_PERIOD_US - 1u; /* one control period */
    TIM_EGR(TIM6_BASE) = 1u;
    TIM_SR(TIM6_BASE) = 0;
    TIM_DIER(TIM6_BASE) = 1u;
    NVIC_IPR_BYTE(IRQ_TIM6_DAC) = 0x40u; /* control above the UART (lower number = higher priority) */
    NVIC_IPR_BYTE(IRQ_USART2) = 0x80u;
}

static void watchdog_init(void)
{
    IWDG_KR = 0x5555u; /* unlock PR and RLR */
    IWDG_PR = 0u;      /* LSI / 4 */
    IWDG_RLR = WATCHDOG_RELOAD;
    IWDG_KR = 0xCCCCu; /* start; it cannot be stopped */
    IWDG_KR = 0xAAAAu;
}

int main(void)
{
    uint8_t boot_faults = (RCC_CSR & RCC_CSR_IWDGRSTF) ? RIP_FAULT_WATCHDOG : 0u;
    RCC_CSR |= RCC_CSR_RMVF;
    clock_init();
    peripherals_init();
    const rip_app_config config = {
        .board = RIP_BOARD_STM32F4,
        .mode = RIP_MODE_LOCAL,
        .link_timeout_us = LINK_TIMEOUT_US,
        .supply_voltage = SUPPLY_VOLTAGE,
        .pwm_max_compare = PWM_MAX_COMPARE,
        .boot_faults = boot_faults,
    };
    rip_app_init(&app, &config);
    rip_app_send_ready(&app);
    watchdog_init();
    TIM_CR1(TIM6_BASE) = TIM_CR1_CEN;
    NVIC_ISER(IRQ_TIM6_DAC / 32u) = 1u << (IRQ_TIM6_DAC % 32u);
    uint32_t steps_at_last_kick = control_steps;
    for (;;) {
        uint8_t byte;
        while (ring_get(&rx_ring, &byte)) {
            /* Commands change the state the control interrupt reads: handle them with it held off. */
            rip_disable_irq();
            rip_app_receive_byte(&app, byte);
            rip_enable_irq();
        }
        rip_disable_irq();
        rip_app_poll(&app);
        rip_enable_irq();
        /* Kick only while the control interrupt keeps running (or the host drives the steps in HIL). */
        if (app.mode == RIP_MODE_HIL || control_steps != steps_at_last_kick) {
            steps_at_last_kick = control_steps;
            hal_watchdog_kick();
        }
    }
}

void TIM6_DAC_IRQHandler(void);
void USART2_IRQHandler(void);

/* Core exceptions, then IRQ 0..54 (RM0390 table 38): USART2 is IRQ 38, TIM6_DAC IRQ 54. */
__attribute__((section(".isr_vector"), used)) void (*const rip_vectors[16 + IRQ_TIM6_DAC + 1])(void) = {
    RIP_CORE_VECTORS,
    [16 ... 16 + IRQ_USART2 - 1] = Default_Handler,
    [16 + IRQ_USART2] = USART2_IRQHandler,
    [16 + IRQ_USART2 + 1 ... 16 + IRQ_TIM6_DAC - 1] = Default_Handler,
    [16 + IRQ_TIM6_DAC] = TIM6_DAC_IRQHandler,
};
