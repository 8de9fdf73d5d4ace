/* QEMU mps2-an386 (Cortex-M4F): the plant is on the host. Encoder counts arrive in SENSOR frames on
 * CMSDK UART0 and the action leaves in ACTION frames; the FPGAIO counter is the clock (clock.c) and SysTick
 * ticks a software watchdog that raises its fault through rip_app_raise. */
#include <stdint.h>

#include "clock.h"
#include "cortex_m.h"
#include "rip_app.h"
#include "rip_hal.h"

#define UART0_DATA RIP_REG32(0x40004000u)
#define UART0_STATE RIP_REG32(0x40004004u) /* bit0 TX full, bit1 RX full */
#define UART0_CTRL RIP_REG32(0x40004008u)  /* bit0 TX enable, bit1 RX enable */
#define UART0_BAUDDIV RIP_REG32(0x40004010u)

/* The host process is the plant: half a second of silence means it is gone (guest time under -icount,
 * where the polling loop advances it at roughly a tenth of real time on this machine). */
#define LINK_TIMEOUT_US 500000u
#define WATCHDOG_TIMEOUT_MS 100u
#define PWM_MAX_COMPARE 1000u

static volatile uint32_t milliseconds;
static volatile uint32_t last_kick_ms;
static rip_app app;

void SysTick_Handler(void)
{
    uint32_t now = ++milliseconds;
    if (now - last_kick_ms > WATCHDOG_TIMEOUT_MS) {
        /* The main loop is stuck: latch the fault, motor off, and send the FAULT frame from here (once),
         * as the STM32 board's interrupts raise theirs. */
        rip_app_raise(&app, RIP_FAULT_WATCHDOG);
    }
}

void hal_uart_write(const uint8_t *data, size_t length)
{
    /* Called from the main loop and from SysTick's watchdog: a whole frame with interrupts off, so the
     * watchdog's FAULT frame never lands inside another one. */
    uint32_t primask = rip_irq_save();
    for (size_t i = 0; i < length; ++i) {
        while (UART0_STATE & 1u) {
        }
        UART0_DATA = data[i];
    }
    rip_irq_restore(primask);
}

void hal_motor_apply(rip_pwm pwm)
{
    /* No motor: the applied action travels in the ACTION frame. */
    (void)pwm;
}

/* No bridge: after a fault the firmware goes silent and the host stops on the missing ACTION frame. */
void hal_bridge_off(void) {}

void hal_encoders_zero(void) {}
int32_t hal_encoder_arm(void) { return 0; }
int32_t hal_encoder_pendulum(void) { return 0; }
void hal_watchdog_kick(void) { last_kick_ms = milliseconds; }

int main(void)
{
    rip_stack_guard_init();
    UART0_BAUDDIV = 16u; /* QEMU ignores the rate but needs a legal divider (>= 16) */
    UART0_CTRL = 3u;
    qemu_clock_start();
    SYST_RVR = QEMU_FPGA_CLOCK_HZ / 1000u - 1u;
    SYST_CVR = 0;
    SYST_CSR = 7u; /* processor clock, interrupt, enable */
    const rip_app_config config = {
        .board = RIP_BOARD_QEMU,
        .mode = RIP_MODE_HIL,
        .link_timeout_us = LINK_TIMEOUT_US,
        .supply_voltage = RIP_MAX_VOLTAGE_V,
        .pwm_max_compare = PWM_MAX_COMPARE,
        .boot_faults = 0,
    };
    rip_app_init(&app, &config);
    rip_app_send_ready(&app);
    for (;;) {
        while (UART0_STATE & 2u) {
            rip_app_receive_byte(&app, (uint8_t)UART0_DATA);
        }
        rip_app_poll(&app);
        hal_watchdog_kick();
    }
}
