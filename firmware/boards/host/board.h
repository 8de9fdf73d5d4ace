#ifndef RIP_HOST_BOARD_H
#define RIP_HOST_BOARD_H

#include <stddef.h>
#include <stdint.h>

#include "rip_hal.h"

#define HOST_UART_CAPACITY 4096u

extern uint32_t host_clock_us;      /* the fake clock (us) */
extern uint32_t host_clock_step_us; /* added to it at every hal_time_us() reading */
extern uint8_t host_uart_out[HOST_UART_CAPACITY];
extern size_t host_uart_length;
extern rip_pwm host_motor;
extern uint32_t host_motor_writes;
extern uint32_t host_bridge_offs;   /* hal_bridge_off calls (the fault handlers' path) */
extern uint32_t host_encoder_zeros; /* hal_encoders_zero calls */
extern uint32_t host_watchdog_kicks;

void host_board_reset(void);

#endif
