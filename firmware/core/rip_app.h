/* The firmware application shared by all boards: frames in, control steps, frames out. */
#ifndef RIP_APP_H
#define RIP_APP_H

#include <stdbool.h>
#include <stdint.h>

#include "rip_control.h"
#include "rip_protocol.h"

typedef struct {
    rip_controller controller;
    rip_frame_decoder decoder;
    rip_mode mode;
    uint8_t board;
    uint8_t telemetry_divider; /* telemetry every n-th step, 0 = off */
    bool recording;            /* a RECORD frame every control step */
    uint32_t step;             /* steps since the last ARM */
    uint32_t last_heard_us;    /* time of the last valid frame (link supervision) */
    uint32_t last_step_us;     /* duration of the last control step (us) */
    uint32_t deadline_us;      /* a control step longer than this is a missed deadline */
    uint32_t link_timeout_us;
    float supply_voltage;
    uint16_t pwm_max_compare;
} rip_app;

typedef struct {
    uint8_t board;
    rip_mode mode;
    uint32_t link_timeout_us;
    float supply_voltage;
    uint16_t pwm_max_compare;
    uint8_t boot_faults; /* e.g. RIP_FAULT_WATCHDOG after a watchdog reset: boot straight into FAULT */
} rip_app_config;

void rip_app_init(rip_app *app, const rip_app_config *config);
/* READY frame: protocol version, plant constants, policy kind. */
void rip_app_send_ready(rip_app *app);
/* Feed one received byte; a complete SENSOR frame runs the control step (HIL mode). */
void rip_app_receive_byte(rip_app *app, uint8_t byte);
/* One control step from the given counts (the board's timer interrupt in local modes). */
void rip_app_control_step(rip_app *app, int32_t arm_count, int32_t pendulum_count);
/* Background checks: link supervision in HIL and supervised modes. */
void rip_app_poll(rip_app *app);
/* A board-detected fault (deadline overrun, watchdog): latch it, motor off, report. */
void rip_app_raise(rip_app *app, uint8_t faults);

#endif
