/* NUCLEO-F446RE board layer: 84 MHz from the HSI PLL; TIM2 (PA0/PA1) and TIM3 (PA6/PA7) in quadrature
 * encoder mode for the arm and the pendulum; TIM1 CH1 (PA8) 20 kHz PWM into an H-bridge with direction
 * inputs INA (PB4) and INB (PB5); USART2 (PA2/PA3, the ST-LINK virtual COM port /dev/ttyACM0) at 115200;
 * TIM6 interrupts at 1/Ts and runs the control step; TIM5 counts microseconds; the independent watchdog
 * resets the MCU when the control loop stops, and the firmware then boots into FAULT.
 * At power-on the arm must be centred and the pendulum hanging: the encoders count from there.
 *
 * The same image runs in QEMU's netduinoplus2 (STM32F405), which models the USART and TIM2-5 but not the
 * RCC (it reads 0, which silicon never does: HSIRDY is set out of reset), TIM1, TIM6, GPIO, IWDG, PWR or
 * FLASH (writes ignored). The differences are `on_emulator` below: no clock set-up to wait for, TIM2-5
 * counting at QEMU's 1 GHz, no DBGMCU and no reset flags; docs/firmware.md lists them. With
 * no TIM6 there, only the HIL lock-step mode runs. */
#include <stdbool.h>
#include <stdint.h>

#include "rip_app.h"
#include "rip_hal.h"
#include "stm32f446.h"
#include "vectors_core.h"

#define HSI_HZ 16000000u
#define PLL_HZ 84000000u
#define EMULATOR_TIMER_HZ 1000000000u /* QEMU 7.2's TIM2-5 model ignores the bus clock */
#define PWM_HZ 20000u
#define BAUDRATE 115200u
#define LINK_TIMEOUT_US 100000u          /* supervised mode: 20 periods without a frame from the host */
#define CLOCK_READY_POLLS 100000u        /* bounded waits: PLL lock ~100 us, LSI start ~40 us */
#define WATCHDOG_RELOAD 160u             /* LSI 32 kHz / 4 = 8 kHz: 20 ms, four control periods */
#define SUPPLY_VOLTAGE RIP_MAX_VOLTAGE_V /* H-bridge supply; set it if it is above motor.max_voltage */
#define RING_SIZE 256u
/* +1 or -1 per encoder (make ARM_ENCODER_SIGN=-1 ...): which way a channel counts depends on the wiring; the
 * first power-up check in docs/hardware.md shows it. */
#ifndef RIP_ARM_ENCODER_SIGN
#define RIP_ARM_ENCODER_SIGN 1
#endif
#ifndef RIP_PENDULUM_ENCODER_SIGN
#define RIP_PENDULUM_ENCODER_SIGN 1
#endif
/* The UART's receive interrupt outranks the control tick: a control step lasts several byte times at
 * 115200 baud and the USART holds one byte, so a lower priority would lose host commands (DISARM too).
 * The main loop masks only the tick (BASEPRI) while it handles a command or a HIL step. */
#define PRIORITY_USART2 0x40u
#define PRIORITY_CONTROL_TICK 0x80u

typedef struct {
    volatile uint8_t data[RING_SIZE];
    volatile uint16_t head;
    volatile uint16_t tail;
} ring;

static ring tx_ring, rx_ring;
static rip_app app;
static volatile uint32_t control_steps;
static bool on_emulator;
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
    /* Called from the control interrupt and from the main loop: the ring is filled with interrupts off,
     * restored to what the caller had. A full ring drops the rest of the frame; the host counts it as
     * truncated. Pending the interrupt starts the transmission at once (QEMU's USART never raises it
     * for TXE; on silicon it only comes sooner). */
    uint32_t primask = rip_irq_save();
    for (size_t i = 0; i < length && ring_put(&tx_ring, data[i]); ++i) {
    }
    USART_CR1(USART2_BASE) |= USART_CR1_TXEIE;
    NVIC_ISPR(IRQ_USART2 / 32u) = 1u << (IRQ_USART2 % 32u);
    rip_irq_restore(primask);
}

static void pwm_off_now(void)
{
    /* CCR1 is preloaded: the update event moves the 0 into the compare now, not at the next period. */
    TIM_CCR1(TIM1_BASE) = 0;
    TIM_EGR(TIM1_BASE) = TIM_EGR_UG;
}

void hal_bridge_off(void)
{
    /* MOE off with OSSI set drives OC1 to its idle level (low) rather than releasing the pin, then both
     * direction inputs low: off at the pins, whatever state TIM1 and the app were in. */
    TIM_BDTR(TIM1_BASE) = TIM_BDTR_OSSI | TIM_BDTR_OSSR;
    pwm_off_now();
    GPIO_BSRR(GPIOB_BASE) = (1u << (4 + 16)) | (1u << (5 + 16));
}

void hal_motor_apply(rip_pwm pwm)
{
    static int8_t direction;
    if (pwm.direction != direction) {
        /* Change direction with the bridge off, so it never drives both ways. */
        pwm_off_now();
        GPIO_BSRR(GPIOB_BASE) = (1u << (4 + 16)) | (1u << (5 + 16));
        if (pwm.direction > 0) {
            GPIO_BSRR(GPIOB_BASE) = 1u << 4;
        } else if (pwm.direction < 0) {
            GPIO_BSRR(GPIOB_BASE) = 1u << 5;
        }
        direction = pwm.direction;
    }
    if (pwm.direction == 0 || pwm.compare == 0) {
        pwm_off_now();
    } else {
        TIM_CCR1(TIM1_BASE) = pwm.compare;
    }
}

int32_t hal_encoder_arm(void) { return RIP_ARM_ENCODER_SIGN * (int32_t)TIM_CNT(TIM2_BASE); }

void hal_encoders_zero(void)
{
    TIM_CNT(TIM2_BASE) = 0;
    TIM_CNT(TIM3_BASE) = 0;
    pendulum_raw = 0;
    pendulum_count = 0;
}

int32_t hal_encoder_pendulum(void)
{
    /* TIM3 is 16 bits: extend it by the signed difference since the last reading (read every period). */
    uint16_t raw = (uint16_t)TIM_CNT(TIM3_BASE);
    pendulum_count += RIP_PENDULUM_ENCODER_SIGN * (int16_t)(raw - pendulum_raw);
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
    if (USART_SR(USART2_BASE) & (USART_SR_RXNE | USART_SR_ORE)) {
        ring_put(&rx_ring, (uint8_t)USART_DR(USART2_BASE)); /* reading DR also clears an overrun */
    }
    if (USART_CR1(USART2_BASE) & USART_CR1_TXEIE) {
        /* As many bytes as the data register takes now: one or two on silicon (TXE then interrupts again),
         * the whole ring in QEMU, whose USART sends at once. */
        uint8_t byte;
        while ((USART_SR(USART2_BASE) & USART_SR_TXE) && ring_get(&tx_ring, &byte)) {
            USART_DR(USART2_BASE) = byte;
        }
        if (tx_ring.tail == tx_ring.head) {
            USART_CR1(USART2_BASE) &= ~USART_CR1_TXEIE;
        }
    }
}

typedef struct {
    uint32_t timer_hz; /* TIM1-TIM6 input clock */
    uint32_t apb1_hz;  /* USART2 */
} clocks;

static bool wait_for(volatile uint32_t *reg, uint32_t mask, uint32_t value)
{
    for (uint32_t polls = 0; polls < CLOCK_READY_POLLS; ++polls) {
        if ((*reg & mask) == value) {
            return true;
        }
    }
    return false;
}

static clocks clock_init(void)
{
    if (on_emulator) {
        return (clocks){EMULATOR_TIMER_HZ, HSI_HZ};
    }
    RCC_APB1ENR |= 1u << 28; /* PWR */
    PWR_CR |= 3u << 14;      /* voltage scale 1 */
    FLASH_ACR = (1u << 8) | (1u << 9) | (1u << 10) | 2u; /* prefetch, caches, 2 wait states at 84 MHz */
    /* HSI 16 MHz / M 16 * N 336 / P 4 = 84 MHz; Q 7 = 48 MHz; R 2 (unused, but 0 is not a legal divider). */
    RCC_PLLCFGR = 16u | (336u << 6) | (1u << 16) | (0u << 22) | (7u << 24) | (2u << 28);
    RCC_CR |= RCC_CR_PLLON;
    if (!wait_for(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY)) {
        /* No lock: stay on the HSI; every rate below is computed from the clock actually running. */
        return (clocks){HSI_HZ, HSI_HZ};
    }
    RCC_CFGR = (4u << 10) | 2u; /* APB1 = HCLK / 2, APB2 = HCLK, system clock = PLL */
    if (!wait_for(&RCC_CFGR, 3u << 2, 2u << 2)) {
        return (clocks){HSI_HZ, HSI_HZ};
    }
    return (clocks){PLL_HZ, PLL_HZ / 2u}; /* APB1 timers run at twice their bus: 84 MHz like APB2's */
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

static void peripherals_init(clocks clock)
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
    if (!on_emulator) {
        /* A debugger halt stops TIM1 and disables its outputs (QEMU has no DBGMCU to write). */
        DBGMCU_APB2_FZ |= DBGMCU_APB2_FZ_TIM1_STOP;
    }
    TIM_PSC(TIM1_BASE) = 0;
    TIM_ARR(TIM1_BASE) = clock.timer_hz / PWM_HZ - 1u;
    TIM_CCR1(TIM1_BASE) = 0;
    TIM_CCMR1(TIM1_BASE) = (6u << 4) | (1u << 3); /* PWM mode 1, preload */
    TIM_CCER(TIM1_BASE) = 1u;                     /* CC1E */
    TIM_BDTR(TIM1_BASE) = TIM_BDTR_MOE | TIM_BDTR_OSSI | TIM_BDTR_OSSR; /* outputs on; off means low */
    TIM_EGR(TIM1_BASE) = TIM_EGR_UG;
    TIM_CR1(TIM1_BASE) = TIM_CR1_ARPE | TIM_CR1_CEN;

    TIM_PSC(TIM5_BASE) = clock.timer_hz / 1000000u - 1u; /* 1 MHz: microseconds */
    TIM_ARR(TIM5_BASE) = 0xFFFFFFFFu;
    TIM_EGR(TIM5_BASE) = 1u;
    TIM_CR1(TIM5_BASE) = TIM_CR1_CEN;

    pin_alternate(GPIOA_BASE, 2, 7); /* USART2_TX */
    pin_alternate(GPIOA_BASE, 3, 7); /* USART2_RX */
    USART_BRR(USART2_BASE) = (clock.apb1_hz + BAUDRATE / 2u) / BAUDRATE;
    USART_CR1(USART2_BASE) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_ISER(IRQ_USART2 / 32u) = 1u << (IRQ_USART2 % 32u);

    TIM_PSC(TIM6_BASE) = clock.timer_hz / 1000000u - 1u;
    TIM_ARR(TIM6_BASE) = RIP_PERIOD_US - 1u; /* one control period */
    TIM_EGR(TIM6_BASE) = 1u;
    TIM_SR(TIM6_BASE) = 0;
    TIM_DIER(TIM6_BASE) = 1u;
    NVIC_IPR_BYTE(IRQ_USART2) = PRIORITY_USART2; /* lower number = higher priority */
    NVIC_IPR_BYTE(IRQ_TIM6_DAC) = PRIORITY_CONTROL_TICK;
}

static void watchdog_init(void)
{
    /* RM0390 21.3.2's order: the LSI running, start, unlock, prescaler and reload, wait for the update.
     * Starting the IWDG also starts the LSI; asking for it first bounds the wait on a clock that fails. */
    RCC_CSR |= RCC_CSR_LSION;
    wait_for(&RCC_CSR, RCC_CSR_LSIRDY, on_emulator ? 0u : RCC_CSR_LSIRDY);
    IWDG_KR = 0xCCCCu; /* start; it cannot be stopped */
    IWDG_KR = 0x5555u; /* unlock PR and RLR */
    IWDG_PR = 0u;      /* LSI / 4 */
    IWDG_RLR = WATCHDOG_RELOAD;
    wait_for(&IWDG_SR, 3u, 0u);
    IWDG_KR = 0xAAAAu;
}

int main(void)
{
    rip_stack_guard_init();
    on_emulator = RCC_CR == 0u;
    /* Only a power-on finds the rig where the counts' zero says it is (the user's set-up step); after any
     * other reset (pin, software, watchdog, brown-out, low-power) it boots into FAULT until a RESET
     * re-zeroes the encoders. The emulator has no reset flags to read. */
    uint32_t reset_flags = RCC_CSR;
    uint8_t boot_faults = 0u;
    if (reset_flags & RCC_CSR_IWDGRSTF) {
        boot_faults |= RIP_FAULT_WATCHDOG;
    }
    if (!on_emulator && !(reset_flags & RCC_CSR_PORRSTF)) {
        boot_faults |= RIP_FAULT_RESTART;
    }
    RCC_CSR |= RCC_CSR_RMVF;
    clocks clock = clock_init();
    peripherals_init(clock);
    const rip_app_config config = {
        .board = RIP_BOARD_STM32F4,
        /* Supervised: a host that goes silent while the motor runs (exited, unplugged) faults the run;
         * MODE LOCAL runs without a host (docs/hardware.md). */
        .mode = RIP_MODE_SUPERVISED,
        .link_timeout_us = LINK_TIMEOUT_US,
        .supply_voltage = SUPPLY_VOLTAGE,
        .pwm_max_compare = (uint16_t)(clock.timer_hz / PWM_HZ),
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
            /* Commands change the state the control interrupt reads: handle them with it held off (the
             * UART's receive keeps running). */
            rip_set_basepri(PRIORITY_CONTROL_TICK);
            rip_app_receive_byte(&app, byte);
            rip_set_basepri(0);
        }
        rip_set_basepri(PRIORITY_CONTROL_TICK);
        rip_app_poll(&app);
        rip_set_basepri(0);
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
