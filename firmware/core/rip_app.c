#include "rip_app.h"

#include "rip_hal.h"
#include "rip_trace.h"

#ifdef RIP_POLICY_Q8
#define RIP_POLICY_KIND 1u
#else
#define RIP_POLICY_KIND 0u
#endif

static void send(uint8_t type, const uint8_t *body, size_t length)
{
    uint8_t wire[RIP_MAX_WIRE];
    hal_uart_write(wire, rip_frame_encode(type, body, length, wire));
}

static void send_fault(rip_app *app, float arm_angle)
{
    const rip_fault_message message = {.faults = app->controller.faults, .step = app->step, .arm_angle = arm_angle};
    uint8_t body[RIP_FAULT_BODY];
    rip_fault_pack(&message, body);
    send(RIP_MSG_FAULT, body, sizeof(body));
}

static void send_status(rip_app *app, bool accepted)
{
    const rip_link_counters *counters = &app->decoder.counters;
    const rip_status_message message = {
        .state = (uint8_t)app->controller.state,
        .faults = app->controller.faults,
        .mode = (uint8_t)app->mode,
        .accepted = accepted ? 1u : 0u,
        .frames_ok = counters->frames_ok,
        .crc_errors = counters->crc_errors,
        .truncated = counters->truncated,
        .oversized = counters->oversized,
        .unknown = counters->unknown,
    };
    uint8_t body[RIP_STATUS_BODY];
    rip_status_pack(&message, body);
    send(RIP_MSG_STATUS, body, sizeof(body));
}

static uint16_t dropped_frames(const rip_link_counters *counters)
{
    uint32_t total = counters->crc_errors + counters->truncated + counters->oversized + counters->unknown;
    return total > 0xFFFFu ? 0xFFFFu : (uint16_t)total;
}

static void send_telemetry(rip_app *app, const rip_step_output *out, rip_pwm pwm)
{
    rip_telemetry_message message = {
        .step = app->step,
        .action = out->action,
        .voltage = out->voltage,
        .step_us = app->last_step_us,
        .state = (uint8_t)app->controller.state,
        .faults = app->controller.faults,
        .mode = (uint8_t)app->mode,
        .direction = pwm.direction,
        .dropped_frames = dropped_frames(&app->decoder.counters),
    };
    for (int i = 0; i < RIP_OBSERVATION_DIM; ++i) {
        message.observation[i] = out->observation[i];
    }
    uint8_t body[RIP_TELEMETRY_BODY];
    rip_telemetry_pack(&message, body);
    send(RIP_MSG_TELEMETRY, body, sizeof(body));
}

void rip_app_init(rip_app *app, const rip_app_config *config)
{
    rip_controller_init(&app->controller);
    rip_decoder_init(&app->decoder);
    app->mode = config->mode;
    app->board = config->board;
    app->telemetry_divider = 0;
    app->recording = false;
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
    const rip_ready_message message = {
        .board = app->board,
        .policy_kind = RIP_POLICY_KIND,
        .state = (uint8_t)app->controller.state,
        .faults = app->controller.faults,
        .config_id = RIP_CONFIG_ID,
        .counts_per_revolution = RIP_COUNTS_PER_REVOLUTION,
        .period_us = RIP_PERIOD_US,
        .max_voltage = RIP_MAX_VOLTAGE_V,
        .arm_limit = RIP_ARM_LIMIT_RAD,
    };
    uint8_t body[RIP_READY_BODY];
    rip_ready_pack(&message, body);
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
        const rip_action_message message = {
            .step = app->step,
            .action = out.action,
            .voltage = out.voltage,
            .duty = (int16_t)(pwm.direction * (int32_t)pwm.compare),
            .state = (uint8_t)app->controller.state,
            .faults = app->controller.faults,
        };
        uint8_t body[RIP_ACTION_BODY];
        rip_action_pack(&message, body);
        send(RIP_MSG_ACTION, body, sizeof(body));
    }
    if (out.new_faults) {
        send_fault(app, rip_angle_from_count(arm_count));
    }
    if (app->telemetry_divider && app->step % app->telemetry_divider == 0) {
        send_telemetry(app, &out, pwm);
    }
    if (app->recording) {
        const rip_record_message record = {
            .step = app->step,
            .arm_count = arm_count,
            .pendulum_count = pendulum_count,
            .voltage = out.voltage,
            .step_us = elapsed > 0xFFFFu ? 0xFFFFu : (uint16_t)elapsed,
            .state = (uint8_t)app->controller.state,
            .faults = app->controller.faults,
        };
        uint8_t body[RIP_RECORD_BODY];
        rip_record_pack(&record, body);
        send(RIP_MSG_RECORD, body, sizeof(body));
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
    case RIP_COMMAND_RECORD:
        app->recording = argument != 0;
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
    case RIP_MSG_COMMAND: {
        rip_command_message command;
        rip_command_unpack(decoder->body, &command);
        handle_command(app, (rip_command)command.command, command.argument);
        break;
    }
    case RIP_MSG_EXCITE: {
        rip_excite_message request;
        rip_excite_unpack(decoder->body, &request);
        bool accepted = rip_controller_excite(&app->controller, &request);
        if (accepted) {
            app->step = 0;
        }
        send_status(app, accepted);
        break;
    }
    case RIP_MSG_SENSOR:
        if (app->mode == RIP_MODE_HIL) {
            rip_sensor_message sensor;
            rip_sensor_unpack(decoder->body, &sensor);
            /* The host's step number is authoritative: the ACTION reply carries it back. */
            app->step = sensor.step;
            rip_app_control_step(app, sensor.arm_count, sensor.pendulum_count);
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
