/* The host board: a HAL whose peripherals are memory, for the unit tests and harnesses. The same file is
 * compiled with the host gcc and cross-compiled into the unit-test image run on QEMU. */
#include "board.h"

#include <string.h>

uint32_t host_clock_us;
uint32_t host_clock_step_us;
uint8_t host_uart_out[HOST_UART_CAPACITY];
size_t host_uart_length;
rip_pwm host_motor;
uint32_t host_motor_writes;
uint32_t host_watchdog_kicks;
uint32_t host_bridge_offs;
uint32_t host_encoder_zeros;

uint32_t hal_time_us(void)
{
    /* Each reading advances the fake clock, so a test can make a control step "take" any time. */
    uint32_t now = host_clock_us;
    host_clock_us += host_clock_step_us;
    return now;
}

void hal_uart_write(const uint8_t *data, size_t length)
{
    if (length > HOST_UART_CAPACITY - host_uart_length) {
        length = HOST_UART_CAPACITY - host_uart_length;
    }
    memcpy(host_uart_out + host_uart_length, data, length);
    host_uart_length += length;
}

void hal_motor_apply(rip_pwm pwm)
{
    host_motor = pwm;
    host_motor_writes++;
}

void hal_bridge_off(void)
{
    host_motor = (rip_pwm){0, 0};
    host_bridge_offs++;
}

void hal_encoders_zero(void) { host_encoder_zeros++; }

int32_t hal_encoder_arm(void) { return 0; }
int32_t hal_encoder_pendulum(void) { return 0; }
void hal_watchdog_kick(void) { host_watchdog_kicks++; }

void host_board_reset(void)
{
    host_clock_us = 0;
    host_clock_step_us = 0;
    host_uart_length = 0;
    host_motor = (rip_pwm){0, 0};
    host_motor_writes = 0;
    host_watchdog_kicks = 0;
    host_bridge_offs = 0;
    host_encoder_zeros = 0;
}
