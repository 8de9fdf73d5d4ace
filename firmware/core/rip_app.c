#include "rip_app.h"

#include "rip_hal.h"
#include "rip_trace.h"

#ifdef RIP_POLICY_Q8
#define RIP_POLICY_KIND 1u
#else
#define RIP_POLICY_KIND 0u
#endif

/* Distinct stores keep the compiler from merging the trace functions into one address. */
volatile uint8_t rip_trace_point;
__attribute__((noinline)) void rip_trace_step_begin(void) { rip_trace_point = 1; }
__attribute__((noinline)) void rip_trace_step_end(void) { rip_trace_point = 2; }
__attribute__((noinline)) void rip_trace_policy_begin(void) { rip_trace_point = 3; }
__attribute__((noinline)) void rip_trace_policy_end(void) { rip_trace_point = 4; }

static void send(uint8_t type, const uint8_t *body, size_t length)
{
    uint8_t wire[RIP_MAX_WIRE];
    hal_uart_write(wire, rip_frame_encode(type, body, length, wire));
}

static void send_fault(rip_app *app, float arm_angle)
{
    uint8_t body[RIP_FAULT_BODY];
    body[0] = app->controller.faults;
    rip_put_u32(body + 1, app->step);
    rip_put_f32(body + 5, arm_angle);
    send(RIP_MSG_FAULT, body, sizeof(body));
}

static void send_status(rip_app *app, bool accepted)
{
    uint8_t body[RIP_STATUS_BODY];
    const rip_link_counters *counters = &app->decoder.counters;
    body[0] = (uint8_t)app->controller.state;
    body[1] = app->controller.faults;
    body[2] = (uint8_t)app->mode;
    body[3] = accepted ? 1u : 0u;
    rip_put_u32(body + 4, counters->frames_ok);
    rip_put_u32(body + 8, counters->crc_errors);
    rip_put_u32(body + 12, counters->truncated);
    rip_put_u32(body + 16, counters->oversized);
    rip_put_u32(body + 20, counters->unknown);
    send(RIP_MSG_STATUS, body, sizeof(body));
}

static uint16_t dropped_frames(const rip_link_counters *counters)
{
    uint32_t total = counters->crc_errors + counters->truncated + counters->oversized + counters->unknown;
    return total > 0xFFFFu ? 0xFFFFu : (uint16_t)total;
}

static void send_telemetry(rip_app *app, const rip_step_output *out, rip_pwm pwm)
{
    uint8_t body[RIP_TELEMETRY_BODY];
    rip_put_u32(body, app->step);
    for (int i = 0; i < RIP_OBSERVATION_DIM; ++i) {
        rip_put_f32(body + 4 + 4 * i, out->observation[i]);
    }
    rip_put_f32(body + 32, out->action);
    rip_put_f32(body + 36, out->voltage);
    rip_put_u32(body + 40, app->last_step_us);
    body[44] = (uint8_t)app->controller.state;
    body[45] = app->controller.faults;
    body[46] = (uint8_t)app->mode;
    body[47] = (uint8_t)pwm.direction;
    rip_put_u16(body + 48, dropped_frames(&app->decoder.counters));
    send(RIP_MSG_TELEMETRY, body, sizeof(body));
}

void rip_app_init(rip_app *app, const rip_app_config *config)
{
    rip_controller_init(&app->controller);
    rip_decoder_init(&app->decoder);
    app->mode = config->mode;
    app->board = config->board;
    app->telemetry_divider = 0;
    app->step = 0;
    app->last_heard_us = hal_time_us();
    app->last_step_us = 0;
    app->deadline_us = RIP_PERIOD_US;
    app->link_timeout_us = config->link_timeout_us;
    app->supply_voltage = config->supply_voltage;
    app->pwm_max_compare = config->pwm_max_compare;
    rip_controller_raise(&app->controller, config->boot_faults);
    hal_motor_apply((rip_pwm){0, 0});
}

void rip_app_send_ready(rip_app *app)
{
    uint8_t body[RIP_READY_BODY];
    body[0] = app->board;
    body[1] = RIP_POLICY_KIND;
    body[2] = (uint8_t)app->controller.state;
    body[3] = app->controller.faults;
    rip_put_u32(body + 4, RIP_CONFIG_ID);
    rip_put_u16(body + 8, RIP_COUNTS_PER_REVOLUTION);
    rip_put_u16(body + 10, RIP_PERIOD_US);
    rip_put_f32(body + 12, RIP_MAX_VOLTAGE_V);
    rip_put_f32(body + 16, RIP_ARM_LIMIT_RAD);
    send(RIP_MSG_READY, body, sizeof(body));
}

void rip_app_raise(rip_app *app, uint8_t faults)
{
    if (rip_controller_raise(&app->controller, faults)) {
        hal_motor_apply((rip_pwm){0, 0});
        send_fault(app, app->controller.filter.previous_angle[0]);
    }
}

void rip_app_control_step(rip_app *app, int32_t arm_count, int32_t pendulum_count)
{
    rip_trace_step_begin();
    uint32_t start = hal_time_us();
    rip_step_output out;
    rip_controller_step(&app->controller, arm_count, pendulum_count, &out);
    uint32_t elapsed = hal_time_us() - start;
    if (elapsed > app->deadline_us) {
        out.new_faults |= rip_controller_raise(&app->controller, RIP_FAULT_DEADLINE);
        out.action = 0.0f;
        out.voltage = 0.0f;
    }
    rip_pwm pwm = {0, 0};
    if (app->controller.state == RIP_STATE_RUN) {
        pwm = rip_pwm_from_voltage(out.voltage, app->supply_voltage, app->pwm_max_compare);
    }
    hal_motor_apply(pwm);
    if (app->mode == RIP_MODE_HIL) {
        uint8_t body[RIP_ACTION_BODY];
        rip_put_u32(body, app->step);
        rip_put_f32(body + 4, out.action);
        rip_put_f32(body + 8, out.voltage);
        rip_put_u16(body + 12, (uint16_t)(int16_t)(pwm.direction * (int32_t)pwm.compare));
        body[14] = (uint8_t)app->controller.state;
        body[15] = app->controller.faults;
        send(RIP_MSG_ACTION, body, sizeof(body));
    }
    if (out.new_faults) {
        send_fault(app, rip_angle_from_count(arm_count));
    }
    if (app->telemetry_divider && app->step % app->telemetry_divider == 0) {
        send_telemetry(app, &out, pwm);
    }
    app->last_step_us = elapsed;
    app->step++;
    rip_trace_step_end();
}

static void handle_command(rip_app *app, rip_command command, uint8_t argument)
{
    bool accepted;
    switch (command) {
    case RIP_COMMAND_MODE:
        accepted = app->controller.state != RIP_STATE_RUN && argument <= RIP_MODE_HIL;
        if (accepted) {
            app->mode = (rip_mode)argument;
        }
        break;
    case RIP_COMMAND_PING:
        accepted = true;
        break;
    case RIP_COMMAND_TELEMETRY:
        app->telemetry_divider = argument;
        accepted = true;
        break;
    case RIP_COMMAND_READY:
        rip_app_send_ready(app);
        accepted = true;
        break;
    default: {
        /* After a restart the counts start from wherever the rig was: a RESET (with the arm centred and the
         * pendulum hanging, docs/hardware.md) sets the zero again. Other faults keep the zero: after an
         * arm-limit fault the arm is at its limit, not centred. */
        bool rezero = command == RIP_COMMAND_RESET && (app->controller.faults & RIP_FAULT_RESTART);
        accepted = rip_controller_command(&app->controller, command);
        if (accepted && rezero) {
            hal_encoders_zero();
        }
        if (accepted && command == RIP_COMMAND_ARM) {
            app->step = 0;
        }
        if (app->controller.state != RIP_STATE_RUN) {
            hal_motor_apply((rip_pwm){0, 0});
        }
        break;
    }
    }
    send_status(app, accepted);
}

void rip_app_receive_byte(rip_app *app, uint8_t byte)
{
    rip_frame_decoder *decoder = &app->decoder;
    if (!rip_decoder_feed(decoder, byte)) {
        return;
    }
    app->last_heard_us = hal_time_us();
    switch (decoder->type) {
    case RIP_MSG_COMMAND:
        handle_command(app, (rip_command)decoder->body[0], decoder->body[1]);
        break;
    case RIP_MSG_SENSOR:
        if (app->mode == RIP_MODE_HIL) {
            /* The host's step number is authoritative: the ACTION reply carries it back. */
            app->step = rip_get_u32(decoder->body);
            rip_app_control_step(app, (int32_t)rip_get_u32(decoder->body + 4),
                                 (int32_t)rip_get_u32(decoder->body + 8));
        }
        break;
    default:
        /* Firmware-to-host messages echoed back are valid frames but not requests: ignored. */
        break;
    }
}

void rip_app_poll(rip_app *app)
{
    bool supervised = app->mode == RIP_MODE_HIL || app->mode == RIP_MODE_SUPERVISED;
    if (supervised && app->controller.state == RIP_STATE_RUN &&
        hal_time_us() - app->last_heard_us > app->link_timeout_us) {
        rip_app_raise(app, RIP_FAULT_LINK_LOSS);
    }
}
