/* The board layer: the only functions the portable core needs from a target (boards/<target>/board.c). */
#ifndef RIP_HAL_H
#define RIP_HAL_H

#include <stddef.h>
#include <stdint.h>

#include "rip_control.h"

/* Microseconds since boot, wrapping at 2^32. */
uint32_t hal_time_us(void);
/* Queue bytes for the UART; never blocks for longer than the bytes take on the wire. */
void hal_uart_write(const uint8_t *data, size_t length);
/* Drive the H-bridge (compare 0 = motor off, at once: not at the next PWM period). */
void hal_motor_apply(rip_pwm pwm);
/* Force the bridge off at its pins whatever the timer and the app's state: called from the fault
 * handlers with a fresh stack, so it touches only peripheral registers. */
void hal_bridge_off(void);
/* Raw encoder counts; boards whose plant is on the host (QEMU) return 0 (samples arrive in SENSOR frames). */
int32_t hal_encoder_arm(void);
int32_t hal_encoder_pendulum(void);
/* Count from here: the present positions become arm centred and pendulum hanging (boards whose plant is
 * on the host do nothing). */
void hal_encoders_zero(void);
/* Tell the watchdog the main loop is alive. */
void hal_watchdog_kick(void);

#endif
