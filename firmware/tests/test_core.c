/* Unit tests of the portable core: protocol, observation, velocity filter, clamp/PWM, state machine and the
 * application's frame handling. Built for the host (gcc) and for QEMU (arm-none-eabi-gcc, semihosting). */
#include <stdint.h>
#include <string.h>

#include "board.h"
#include "rip_app.h"
#include "rip_control.h"
#include "rip_policy.h"
#include "rip_protocol.h"
#include "unit.h"

int unit_failures;
int unit_checks;

typedef struct {
    uint8_t type;
    uint8_t body[RIP_MAX_PAYLOAD];
    size_t length;
} frame;

/* The frames the firmware wrote to the host board's UART since the last reset of the board. */
static int sent_frames(frame *frames, int capacity)
{
    rip_frame_decoder decoder;
    rip_decoder_init(&decoder);
    int count = 0;
    for (size_t i = 0; i < host_uart_length && count < capacity; ++i) {
        if (rip_decoder_feed(&decoder, host_uart_out[i])) {
            frames[count].type = decoder.type;
            memcpy(frames[count].body, decoder.body, decoder.body_length);
            frames[count].length = decoder.body_length;
            count++;
        }
    }
    return count;
}

static int feed_wire(rip_frame_decoder *decoder, const uint8_t *wire, size_t length)
{
    int accepted = 0;
    for (size_t i = 0; i < length; ++i) {
        accepted += rip_decoder_feed(decoder, wire[i]);
    }
    return accepted;
}

static void test_crc16_check_value(void)
{
    /* The catalogue check value of CRC-16/CCITT-FALSE. */
    CHECK_INT(rip_crc16((const uint8_t *)"123456789", 9), 0x29B1);
}

static void test_cobs_known_encodings(void)
{
    uint8_t out[16];
    const uint8_t zero[] = {0x00};
    CHECK_INT(rip_cobs_encode(zero, 1, out), 2);
    CHECK(out[0] == 0x01 && out[1] == 0x01);
    const uint8_t mixed[] = {0x11, 0x22, 0x00, 0x33};
    CHECK_INT(rip_cobs_encode(mixed, 4, out), 5);
    const uint8_t expected[] = {0x03, 0x11, 0x22, 0x02, 0x33};
    CHECK(memcmp(out, expected, 5) == 0);
    uint8_t decoded[16];
    CHECK_INT(rip_cobs_decode(expected, 5, decoded, sizeof(decoded)), 4);
    CHECK(memcmp(decoded, mixed, 4) == 0);
    const uint8_t bad_length[] = {0x05, 0x11};
    CHECK_INT(rip_cobs_decode(bad_length, 2, decoded, sizeof(decoded)), 0);
}

static void test_every_message_type_round_trips(void)
{
    const uint8_t types[] = {RIP_MSG_READY, RIP_MSG_SENSOR, RIP_MSG_ACTION, RIP_MSG_TELEMETRY,
                             RIP_MSG_COMMAND, RIP_MSG_STATUS, RIP_MSG_FAULT};
    for (size_t t = 0; t < sizeof(types); ++t) {
        uint8_t body[RIP_MAX_BODY];
        size_t length = rip_body_size(types[t]);
        for (size_t i = 0; i < length; ++i) {
            body[i] = (uint8_t)(i * 37u + t); /* includes zeros, which COBS must carry */
        }
        uint8_t wire[RIP_MAX_WIRE];
        size_t wire_length = rip_frame_encode(types[t], body, length, wire);
        CHECK(wire_length > length + RIP_FRAME_OVERHEAD);
        CHECK(memchr(wire, 0, wire_length - 1) == NULL);
        rip_frame_decoder decoder;
        rip_decoder_init(&decoder);
        CHECK_INT(feed_wire(&decoder, wire, wire_length), 1);
        CHECK_INT(decoder.type, types[t]);
        CHECK_INT(decoder.body_length, length);
        CHECK(memcmp(decoder.body, body, length) == 0);
    }
    uint8_t value[4];
    rip_put_f32(value, -1.5f);
    CHECK(rip_get_f32(value) == -1.5f);
    rip_put_u32(value, 0xA1B2C3D4u);
    CHECK(value[0] == 0xD4 && value[3] == 0xA1);
}

static void test_bad_frames_are_dropped_and_counted(void)
{
    rip_frame_decoder decoder;
    rip_decoder_init(&decoder);
    uint8_t body[RIP_SENSOR_BODY] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};
    uint8_t wire[RIP_MAX_WIRE];
    size_t length = rip_frame_encode(RIP_MSG_SENSOR, body, sizeof(body), wire);

    uint8_t corrupt[RIP_MAX_WIRE];
    memcpy(corrupt, wire, length);
    corrupt[4] ^= 0x40;
    CHECK_INT(feed_wire(&decoder, corrupt, length), 0);
    CHECK_INT(decoder.counters.crc_errors, 1);

    uint8_t truncated[RIP_MAX_WIRE];
    memcpy(truncated, wire, 3);
    truncated[3] = 0;
    CHECK_INT(feed_wire(&decoder, truncated, 4), 0);
    CHECK_INT(decoder.counters.truncated + decoder.counters.crc_errors, 2);

    for (int i = 0; i < 200; ++i) {
        CHECK_INT(rip_decoder_feed(&decoder, 0x55), 0);
    }
    CHECK_INT(rip_decoder_feed(&decoder, 0), 0);
    CHECK_INT(decoder.counters.oversized, 1);

    uint8_t unknown_wire[RIP_MAX_WIRE];
    size_t unknown_length = rip_frame_encode(0x7E, body, 4, unknown_wire);
    CHECK_INT(feed_wire(&decoder, unknown_wire, unknown_length), 0);
    CHECK_INT(decoder.counters.unknown, 1);

    /* A known type with a body of the wrong size but a valid CRC is a truncated frame. */
    uint32_t truncated_before = decoder.counters.truncated;
    size_t short_length = rip_frame_encode(RIP_MSG_SENSOR, body, 8, unknown_wire);
    CHECK_INT(feed_wire(&decoder, unknown_wire, short_length), 0);
    CHECK_INT(decoder.counters.truncated, truncated_before + 1);

    /* After all that garbage the next good frame is accepted. */
    CHECK_INT(feed_wire(&decoder, wire, length), 1);
    CHECK_INT(decoder.counters.frames_ok, 1);
}

static void test_angle_from_count_is_the_encoder_quantum(void)
{
    CHECK_NEAR(rip_angle_from_count((int32_t)RIP_COUNTS_PER_REVOLUTION / 2), 3.14159265, 1e-6);
    CHECK_NEAR(rip_angle_from_count(-1), -RIP_RESOLUTION_RAD, 0.0);
    CHECK_NEAR(rip_angle_from_count(0), 0.0, 0.0);
}

static void test_velocity_filter_starts_at_rest_and_tracks_a_ramp(void)
{
    rip_velocity_filter filter;
    rip_filter_reset(&filter);
    float angle[2] = {0.3f, 3.0f};
    rip_filter_update(&filter, angle);
    CHECK(filter.velocity[0] == 0.0f && filter.velocity[1] == 0.0f);
    const float rate = 2.0f; /* rad/s */
    float expected = 0.0f;
    for (int k = 1; k <= 200; ++k) {
        angle[0] += rate * RIP_PERIOD_S;
        angle[1] -= rate * RIP_PERIOD_S;
        rip_filter_update(&filter, angle);
        if (k == 1) {
            expected = RIP_VELOCITY_FILTER_B * rate;
            CHECK_NEAR(filter.velocity[0], expected, 1e-4);
        }
    }
    CHECK_NEAR(filter.velocity[0], rate, 1e-3);
    CHECK_NEAR(filter.velocity[1], -rate, 1e-3);
}

static void test_observation_is_equation_16(void)
{
    const float angle[2] = {0.5f, 3.14159265f};
    const float velocity[2] = {1.25f, -2.5f};
    float observation[RIP_OBSERVATION_DIM];
    rip_build_observation(angle, velocity, 0.75f, observation);
    CHECK_NEAR(observation[0], sin(0.5), 1e-6);
    CHECK_NEAR(observation[1], cos(0.5), 1e-6);
    CHECK_NEAR(observation[2], 1.25, 0.0);
    CHECK_NEAR(observation[3], 0.0, 1e-6);
    CHECK_NEAR(observation[4], -1.0, 1e-6);
    CHECK_NEAR(observation[5], -2.5, 0.0);
    CHECK_NEAR(observation[6], 0.75, 0.0);
}

static void test_clamp_and_pwm_mapping(void)
{
    CHECK(rip_clamp_action(2.0f) == 1.0f);
    CHECK(rip_clamp_action(-3.0f) == -1.0f);
    CHECK(rip_clamp_action(0.25f) == 0.25f);
    rip_pwm half = rip_pwm_from_voltage(0.5f * RIP_MAX_VOLTAGE_V, RIP_MAX_VOLTAGE_V, 1000);
    CHECK_INT(half.compare, 500);
    CHECK_INT(half.direction, 1);
    rip_pwm beyond = rip_pwm_from_voltage(-10.0f * RIP_MAX_VOLTAGE_V, RIP_MAX_VOLTAGE_V, 1000);
    CHECK_INT(beyond.compare, 1000);
    CHECK_INT(beyond.direction, -1);
    rip_pwm off = rip_pwm_from_voltage(0.0f, RIP_MAX_VOLTAGE_V, 1000);
    CHECK(off.compare == 0 && off.direction == 0);
    rip_pwm not_a_number = rip_pwm_from_voltage(NAN, RIP_MAX_VOLTAGE_V, 1000);
    CHECK(not_a_number.compare == 0 && not_a_number.direction == 0);
    /* A supply above max_voltage gives a proportionally smaller duty. */
    rip_pwm high_supply = rip_pwm_from_voltage(RIP_MAX_VOLTAGE_V, 2.0f * RIP_MAX_VOLTAGE_V, 4200);
    CHECK_INT(high_supply.compare, 2100);
}

static int32_t count_of(float angle) { return (int32_t)floorf(angle / RIP_RESOLUTION_RAD); }

static void test_state_machine(void)
{
    rip_controller controller;
    rip_controller_init(&controller);
    CHECK_INT(controller.state, RIP_STATE_IDLE);
    CHECK(rip_controller_command(&controller, RIP_COMMAND_DISARM));
    CHECK(rip_controller_command(&controller, RIP_COMMAND_ARM));
    CHECK_INT(controller.state, RIP_STATE_RUN);
    CHECK_INT(rip_controller_raise(&controller, RIP_FAULT_LINK_LOSS), RIP_FAULT_LINK_LOSS);
    CHECK_INT(rip_controller_raise(&controller, RIP_FAULT_LINK_LOSS), 0);
    CHECK_INT(controller.state, RIP_STATE_FAULT);
    CHECK(!rip_controller_command(&controller, RIP_COMMAND_ARM));
    CHECK(!rip_controller_command(&controller, RIP_COMMAND_DISARM));
    CHECK_INT(controller.state, RIP_STATE_FAULT);
    CHECK(rip_controller_command(&controller, RIP_COMMAND_RESET));
    CHECK_INT(controller.state, RIP_STATE_IDLE);
    CHECK_INT(controller.faults, 0);
    CHECK(!rip_controller_command(&controller, RIP_COMMAND_PING));
}

static void test_step_acts_only_in_run_and_latches_the_arm_limit(void)
{
    rip_controller controller;
    rip_controller_init(&controller);
    rip_step_output out;
    rip_controller_step(&controller, count_of(0.1f), count_of(3.0f), &out);
    CHECK(out.action == 0.0f && out.voltage == 0.0f);

    rip_controller_command(&controller, RIP_COMMAND_ARM);
    rip_controller_step(&controller, count_of(0.1f), count_of(3.0f), &out);
    float expected = rip_clamp_action(rip_policy_act(out.observation));
    CHECK_NEAR(out.action, expected, 0.0);
    CHECK_NEAR(out.voltage, expected * RIP_MAX_VOLTAGE_V, 0.0);
    CHECK_NEAR(out.observation[2], 0.0, 0.0); /* first sample after ARM: estimator at rest */
    CHECK_NEAR(out.observation[6], 0.0, 0.0);
    rip_controller_step(&controller, count_of(0.1f), count_of(3.0f), &out);
    CHECK_NEAR(out.observation[6], expected, 0.0); /* u_prev */

    rip_controller_step(&controller, count_of(RIP_ARM_LIMIT_RAD + 0.01f), count_of(3.0f), &out);
    CHECK_INT(out.new_faults, RIP_FAULT_ARM_LIMIT);
    CHECK_INT(controller.state, RIP_STATE_FAULT);
    CHECK(out.voltage == 0.0f);
    /* Back inside the travel the fault stays latched and the motor off. */
    rip_controller_step(&controller, count_of(0.0f), count_of(3.0f), &out);
    CHECK_INT(controller.state, RIP_STATE_FAULT);
    CHECK_INT(out.new_faults, 0);
    CHECK(out.voltage == 0.0f);
}

static rip_excite_message prbs_request(float amplitude_v, uint32_t steps, uint16_t hold)
{
    rip_excite_message request = {RIP_EXCITATION_PRBS, amplitude_v, steps, hold, 7u, 0.0f, 0.0f};
    return request;
}

static void test_excitation_prbs_holds_plus_minus_the_clamped_amplitude_then_goes_idle(void)
{
    rip_controller controller;
    rip_controller_init(&controller);
    rip_excite_message request = prbs_request(1000.0f, 50u, 2u); /* far above the clamp */
    CHECK(rip_controller_excite(&controller, &request));
    CHECK_INT(controller.state, RIP_STATE_RUN);
    rip_step_output out;
    float previous = 0.0f;
    int positive = 0, negative = 0;
    for (int step = 0; step < 50; ++step) { /* the arm moving (a still one is an ENCODER fault at this drive) */
        rip_controller_step(&controller, step % 3, (int32_t)RIP_COUNTS_PER_REVOLUTION / 2, &out);
        CHECK(out.action == RIP_EXCITATION_MAX_FRACTION || out.action == -RIP_EXCITATION_MAX_FRACTION);
        CHECK_NEAR(out.voltage, out.action * RIP_MAX_VOLTAGE_V, 0.0);
        if (step % 2 == 1) {
            CHECK(out.action == previous); /* each bit held for hold_steps */
        }
        positive += out.action > 0.0f;
        negative += out.action < 0.0f;
        previous = out.action;
    }
    CHECK(positive > 5 && negative > 5);
    rip_controller_step(&controller, 0, (int32_t)RIP_COUNTS_PER_REVOLUTION / 2, &out);
    CHECK_INT(controller.state, RIP_STATE_IDLE); /* the duration is over: motor off, waiting */
    CHECK(out.voltage == 0.0f);
}

static void test_excitation_chirp_stays_within_its_amplitude_and_bad_requests_are_refused(void)
{
    rip_controller controller;
    rip_controller_init(&controller);
    rip_excite_message chirp = {RIP_EXCITATION_CHIRP, 6.0f, 400u, 0u, 0u, 1.0f, 20.0f};
    CHECK(rip_controller_excite(&controller, &chirp));
    rip_step_output out;
    float largest = 0.0f;
    for (int step = 0; step < 400; ++step) {
        rip_controller_step(&controller, 0, (int32_t)RIP_COUNTS_PER_REVOLUTION / 2, &out);
        if (step == 0) {
            CHECK(out.voltage == 0.0f); /* sin(0) */
        }
        largest = fabsf(out.voltage) > largest ? fabsf(out.voltage) : largest;
    }
    CHECK(largest <= 6.0f + 1e-4f && largest > 5.9f);
    CHECK(!rip_controller_excite(&controller, &chirp)); /* still RUN until the next step ends it */
    rip_controller_step(&controller, 0, (int32_t)RIP_COUNTS_PER_REVOLUTION / 2, &out);
    CHECK_INT(controller.state, RIP_STATE_IDLE);

    rip_excite_message bad[] = {
        prbs_request(NAN, 10u, 1u), prbs_request(-1.0f, 10u, 1u), prbs_request(6.0f, 0u, 1u),
        prbs_request(6.0f, RIP_EXCITATION_MAX_STEPS + 1u, 1u), prbs_request(6.0f, 10u, 0u),
        {RIP_EXCITATION_CHIRP, 6.0f, 10u, 0u, 0u, 1.0f, 0.6f / RIP_PERIOD_S}, /* above half the control rate */
        {RIP_EXCITATION_CHIRP, 6.0f, 10u, 0u, 0u, 0.0f, 5.0f},
        {3u, 6.0f, 10u, 1u, 0u, 0.0f, 0.0f}, /* no such signal */
    };
    for (size_t i = 0; i < sizeof(bad) / sizeof(bad[0]); ++i) {
        CHECK(!rip_controller_excite(&controller, &bad[i]));
        CHECK_INT(controller.state, RIP_STATE_IDLE);
    }
    rip_controller_command(&controller, RIP_COMMAND_ARM);
    rip_excite_message good = prbs_request(6.0f, 10u, 1u);
    CHECK(!rip_controller_excite(&controller, &good)); /* only from IDLE: never over a running policy */
}

static void test_excitation_centring_pulls_the_arm_back_within_the_clamp(void)
{
    rip_controller controller;
    rip_controller_init(&controller);
    rip_excite_message request = prbs_request(0.0f, 100u, 1u);
    request.centring_v_per_rad = 10.0f;
    request.centring_v_s_per_rad = 0.5f;
    CHECK(rip_controller_excite(&controller, &request));
    rip_step_output out;
    for (int step = 0; step < 20; ++step) { /* the arm held at +0.2 rad: the velocity estimate settles at 0 */
        rip_controller_step(&controller, count_of(0.2f), (int32_t)RIP_COUNTS_PER_REVOLUTION / 2, &out);
    }
    float measured = rip_angle_from_count(count_of(0.2f));
    CHECK_NEAR(out.voltage, -10.0f * measured, 1e-3);
    rip_controller_command(&controller, RIP_COMMAND_RESET);
    request.centring_v_per_rad = 1000.0f; /* far above the clamp */
    CHECK(rip_controller_excite(&controller, &request));
    rip_controller_step(&controller, count_of(0.2f), (int32_t)RIP_COUNTS_PER_REVOLUTION / 2, &out);
    CHECK(out.action == -RIP_EXCITATION_MAX_FRACTION);
    rip_controller_command(&controller, RIP_COMMAND_RESET);
    request.centring_v_per_rad = -1.0f; /* a gain that pushes the arm out is refused */
    CHECK(!rip_controller_excite(&controller, &request));
    request.centring_v_per_rad = 1.0f;
    request.centring_v_s_per_rad = NAN;
    CHECK(!rip_controller_excite(&controller, &request));
}

static void test_an_arm_that_never_moves_under_half_the_supply_is_an_encoder_fault(void)
{
    rip_controller controller;
    rip_controller_init(&controller);
    rip_excite_message request = prbs_request(24.0f, 1000u, 1000u); /* one level: half the supply */
    CHECK(rip_controller_excite(&controller, &request));
    rip_step_output out;
    int32_t hanging = (int32_t)RIP_COUNTS_PER_REVOLUTION / 2;
    /* A connected arm moves: a count every few steps keeps the check quiet for as long as it lasts. */
    for (int step = 0; step < 200; ++step) {
        rip_controller_step(&controller, step / 5, hanging, &out);
        CHECK_INT(out.new_faults, 0);
    }
    /* An unplugged encoder: the count stops while the motor is driven. */
    uint32_t steps = 0;
    while (controller.state == RIP_STATE_RUN && steps < 100u) {
        rip_controller_step(&controller, 40, hanging, &out);
        ++steps;
    }
    CHECK_INT(controller.state, RIP_STATE_FAULT);
    CHECK_INT(out.new_faults, RIP_FAULT_ENCODER);
    CHECK_INT(steps, RIP_STALL_STEPS + 1u); /* the step the count stopped, then RIP_STALL_STEPS more */
    CHECK(out.voltage == 0.0f);
    /* Below half the supply a still arm is no fault: a balance holds the arm still at small voltages. */
    rip_controller_command(&controller, RIP_COMMAND_RESET);
    request = prbs_request(11.0f, 1000u, 1000u);
    CHECK(rip_controller_excite(&controller, &request));
    for (int step = 0; step < 200; ++step) {
        rip_controller_step(&controller, 0, hanging, &out);
    }
    CHECK_INT(controller.state, RIP_STATE_RUN);
}

static void test_excitation_keeps_the_arm_limit_fault(void)
{
    rip_controller controller;
    rip_controller_init(&controller);
    rip_excite_message request = prbs_request(6.0f, 100u, 5u);
    CHECK(rip_controller_excite(&controller, &request));
    rip_step_output out;
    rip_controller_step(&controller, 0, (int32_t)RIP_COUNTS_PER_REVOLUTION / 2, &out);
    rip_controller_step(&controller, count_of(RIP_ARM_LIMIT_RAD + 0.01f), (int32_t)RIP_COUNTS_PER_REVOLUTION / 2,
                        &out);
    CHECK_INT(out.new_faults, RIP_FAULT_ARM_LIMIT);
    CHECK_INT(controller.state, RIP_STATE_FAULT);
    CHECK(out.voltage == 0.0f && !rip_excitation_running(&controller.excitation));
}

static void send_to_app(rip_app *app, uint8_t type, const uint8_t *body, size_t length)
{
    uint8_t wire[RIP_MAX_WIRE];
    size_t wire_length = rip_frame_encode(type, body, length, wire);
    for (size_t i = 0; i < wire_length; ++i) {
        rip_app_receive_byte(app, wire[i]);
    }
}

static void command(rip_app *app, uint8_t code, uint8_t argument)
{
    const rip_command_message message = {.command = code, .argument = argument};
    uint8_t body[RIP_COMMAND_BODY];
    rip_command_pack(&message, body);
    send_to_app(app, RIP_MSG_COMMAND, body, sizeof(body));
}

static void sample(rip_app *app, uint32_t step, float arm_angle, float pendulum_angle)
{
    const rip_sensor_message message = {step, count_of(arm_angle), count_of(pendulum_angle)};
    uint8_t body[RIP_SENSOR_BODY];
    rip_sensor_pack(&message, body);
    send_to_app(app, RIP_MSG_SENSOR, body, sizeof(body));
}

/* The received frames decoded by the generated unpack functions. */
static rip_ready_message ready_of(const frame *f)
{
    rip_ready_message message;
    rip_ready_unpack(f->body, &message);
    return message;
}

static rip_status_message status_of(const frame *f)
{
    rip_status_message message;
    rip_status_unpack(f->body, &message);
    return message;
}

static rip_action_message action_of(const frame *f)
{
    rip_action_message message;
    rip_action_unpack(f->body, &message);
    return message;
}

static rip_fault_message fault_of(const frame *f)
{
    rip_fault_message message;
    rip_fault_unpack(f->body, &message);
    return message;
}

static rip_record_message record_of(const frame *f)
{
    rip_record_message message;
    rip_record_unpack(f->body, &message);
    return message;
}

static rip_telemetry_message telemetry_of(const frame *f)
{
    rip_telemetry_message message;
    rip_telemetry_unpack(f->body, &message);
    return message;
}

static void start_app(rip_app *app)
{
    host_board_reset();
    const rip_app_config config = {RIP_BOARD_HOST, RIP_MODE_HIL, 100000u, RIP_MAX_VOLTAGE_V, 1000u, 0};
    rip_app_init(app, &config);
}

static void test_app_ready_command_and_lockstep_action(void)
{
    static rip_app app;
    start_app(&app);
    rip_app_send_ready(&app);
    frame frames[8];
    CHECK_INT(sent_frames(frames, 8), 1);
    CHECK_INT(frames[0].type, RIP_MSG_READY);
    CHECK_INT(ready_of(&frames[0]).counts_per_revolution, RIP_COUNTS_PER_REVOLUTION);
    CHECK_INT(ready_of(&frames[0]).period_us, RIP_PERIOD_US);
    CHECK_INT(ready_of(&frames[0]).config_id, RIP_CONFIG_ID);
    CHECK_INT(ready_of(&frames[0]).board, RIP_BOARD_HOST);

    /* A host attaching later asks for READY again: READY, then the command's STATUS. */
    host_uart_length = 0;
    command(&app, RIP_COMMAND_READY, 0);
    CHECK_INT(sent_frames(frames, 8), 2);
    CHECK_INT(frames[0].type, RIP_MSG_READY);
    CHECK_INT(ready_of(&frames[0]).config_id, RIP_CONFIG_ID);
    CHECK_INT(frames[1].type, RIP_MSG_STATUS);
    CHECK_INT(status_of(&frames[1]).accepted, 1);

    host_uart_length = 0;
    command(&app, RIP_COMMAND_ARM, 0);
    CHECK_INT(sent_frames(frames, 8), 1);
    CHECK_INT(frames[0].type, RIP_MSG_STATUS);
    CHECK_INT(status_of(&frames[0]).state, RIP_STATE_RUN);
    CHECK_INT(status_of(&frames[0]).accepted, 1);

    host_uart_length = 0;
    sample(&app, 41, 0.2f, 3.0f);
    CHECK_INT(sent_frames(frames, 8), 1);
    CHECK_INT(frames[0].type, RIP_MSG_ACTION);
    rip_action_message action = action_of(&frames[0]);
    CHECK_INT(action.step, 41);
    CHECK(action.action >= -1.0f && action.action <= 1.0f);
    CHECK_NEAR(action.voltage, action.action * RIP_MAX_VOLTAGE_V, 0.0);
    CHECK_INT(action.duty, host_motor.direction * (int32_t)host_motor.compare);

    host_uart_length = 0;
    command(&app, RIP_COMMAND_MODE, RIP_MODE_LOCAL);
    CHECK_INT(sent_frames(frames, 8), 1);
    CHECK_INT(status_of(&frames[0]).accepted, 0); /* no mode change while running */
}

static void test_app_faults_on_deadline_and_link_loss(void)
{
    static rip_app app;
    frame frames[8];
    start_app(&app);
    command(&app, RIP_COMMAND_ARM, 0);
    host_uart_length = 0;
    host_clock_step_us = RIP_PERIOD_US + 1u; /* the step "takes" just over one period */
    sample(&app, 0, 0.0f, 3.0f);
    host_clock_step_us = 0;
    int count = sent_frames(frames, 8);
    CHECK_INT(count, 2);
    CHECK_INT(frames[0].type, RIP_MSG_ACTION);
    CHECK_NEAR(action_of(&frames[0]).voltage, 0.0, 0.0);
    CHECK_INT(action_of(&frames[0]).state, RIP_STATE_FAULT);
    CHECK_INT(frames[1].type, RIP_MSG_FAULT);
    CHECK_INT(fault_of(&frames[1]).faults, RIP_FAULT_DEADLINE);
    CHECK(host_motor.compare == 0);

    start_app(&app);
    command(&app, RIP_COMMAND_ARM, 0);
    sample(&app, 0, 0.0f, 3.0f);
    host_uart_length = 0;
    host_clock_us += 50000u;
    rip_app_poll(&app);
    CHECK_INT(sent_frames(frames, 8), 0);
    host_clock_us += 60000u;
    rip_app_poll(&app);
    CHECK_INT(sent_frames(frames, 8), 1);
    CHECK_INT(frames[0].type, RIP_MSG_FAULT);
    CHECK_INT(fault_of(&frames[0]).faults, RIP_FAULT_LINK_LOSS);
    CHECK_INT(app.controller.state, RIP_STATE_FAULT);
    CHECK(host_motor.compare == 0);
    /* Latched: ARM is refused until RESET. */
    host_uart_length = 0;
    command(&app, RIP_COMMAND_ARM, 0);
    command(&app, RIP_COMMAND_RESET, 0);
    command(&app, RIP_COMMAND_ARM, 0);
    CHECK_INT(sent_frames(frames, 8), 3);
    CHECK_INT(status_of(&frames[0]).accepted, 0);
    CHECK_INT(status_of(&frames[1]).state, RIP_STATE_IDLE);
    CHECK_INT(status_of(&frames[2]).state, RIP_STATE_RUN);
}

static void test_supervised_mode_needs_the_host_alive(void)
{
    static rip_app app;
    frame frames[8];
    host_board_reset();
    const rip_app_config config = {RIP_BOARD_HOST, RIP_MODE_LOCAL, 100000u, RIP_MAX_VOLTAGE_V, 1000u, 0};
    rip_app_init(&app, &config);
    command(&app, RIP_COMMAND_MODE, RIP_MODE_SUPERVISED);
    command(&app, RIP_COMMAND_ARM, 0);
    for (int period = 0; period < 30; ++period) {
        host_clock_us += RIP_PERIOD_US;
        rip_app_control_step(&app, period % 3, (int32_t)RIP_COUNTS_PER_REVOLUTION / 2); /* a moving arm */
        if (period % 10 == 0) {
            command(&app, RIP_COMMAND_PING, 0); /* every 50 ms: inside the 100 ms timeout */
        }
        rip_app_poll(&app);
    }
    CHECK_INT(app.controller.state, RIP_STATE_RUN);
    host_uart_length = 0;
    for (int period = 0; period < 30; ++period) { /* 150 ms without a frame */
        host_clock_us += RIP_PERIOD_US;
        rip_app_control_step(&app, period % 3, (int32_t)RIP_COUNTS_PER_REVOLUTION / 2);
        rip_app_poll(&app);
    }
    CHECK_INT(app.controller.state, RIP_STATE_FAULT);
    CHECK_INT(app.controller.faults, RIP_FAULT_LINK_LOSS);
    CHECK(host_motor.compare == 0);
    int count = sent_frames(frames, 8);
    CHECK_INT(count, 1); /* local mode sends no ACTION frames, telemetry is off: only the FAULT report */
    CHECK_INT(frames[0].type, RIP_MSG_FAULT);
}

static void test_app_boots_into_fault_after_a_watchdog_reset(void)
{
    static rip_app app;
    host_board_reset();
    const rip_app_config config = {RIP_BOARD_HOST, RIP_MODE_LOCAL, 0, RIP_MAX_VOLTAGE_V, 1000u, RIP_FAULT_WATCHDOG};
    rip_app_init(&app, &config);
    CHECK_INT(app.controller.state, RIP_STATE_FAULT);
    CHECK_INT(app.controller.faults, RIP_FAULT_WATCHDOG);
    rip_app_control_step(&app, 0, 0);
    CHECK(host_motor.compare == 0);
}

static void test_reset_after_a_restart_rezeroes_the_encoders_and_no_other_reset_does(void)
{
    static rip_app app;
    host_board_reset();
    const rip_app_config config = {RIP_BOARD_HOST, RIP_MODE_LOCAL, 0, RIP_MAX_VOLTAGE_V, 1000u, RIP_FAULT_RESTART};
    rip_app_init(&app, &config);
    CHECK_INT(app.controller.state, RIP_STATE_FAULT);
    command(&app, RIP_COMMAND_ARM, 0);
    CHECK_INT(app.controller.state, RIP_STATE_FAULT); /* no run on a zero that is not the rig's */
    CHECK_INT(host_encoder_zeros, 0);
    command(&app, RIP_COMMAND_RESET, 0);
    CHECK_INT(app.controller.state, RIP_STATE_IDLE);
    CHECK_INT(host_encoder_zeros, 1);
    /* An arm-limit fault leaves the arm at its limit: RESET clears it but keeps the zero. */
    command(&app, RIP_COMMAND_ARM, 0);
    rip_app_control_step(&app, (int32_t)(1.2f * RIP_ARM_LIMIT_RAD * RIP_COUNTS_PER_REVOLUTION / 6.2831853f),
                         (int32_t)RIP_COUNTS_PER_REVOLUTION / 2);
    CHECK_INT(app.controller.faults, RIP_FAULT_ARM_LIMIT);
    command(&app, RIP_COMMAND_RESET, 0);
    CHECK_INT(app.controller.state, RIP_STATE_IDLE);
    CHECK_INT(host_encoder_zeros, 1);
}

static void test_app_telemetry_rate_and_counters(void)
{
    static rip_app app;
    frame frames[16];
    start_app(&app);
    command(&app, RIP_COMMAND_TELEMETRY, 2);
    uint8_t garbage[5] = {0x03, 0x01, 0x02, 0x09, 0x00};
    for (size_t i = 0; i < sizeof(garbage); ++i) {
        rip_app_receive_byte(&app, garbage[i]);
    }
    host_uart_length = 0;
    for (uint32_t step = 0; step < 4; ++step) {
        sample(&app, step, 0.0f, 3.0f);
    }
    int count = sent_frames(frames, 16);
    int telemetry = 0;
    for (int i = 0; i < count; ++i) {
        if (frames[i].type == RIP_MSG_TELEMETRY) {
            telemetry++;
            CHECK_INT(telemetry_of(&frames[i]).dropped_frames, 1); /* the garbage frame, counted */
        }
    }
    CHECK_INT(telemetry, 2);
}

static void test_app_records_every_step_with_the_counts_it_used(void)
{
    static rip_app app;
    frame frames[16];
    start_app(&app);
    command(&app, RIP_COMMAND_RECORD, 1);
    command(&app, RIP_COMMAND_ARM, 0);
    host_uart_length = 0;
    for (uint32_t step = 0; step < 3; ++step) {
        sample(&app, step, 0.1f * (float)step, 3.0f);
    }
    int count = sent_frames(frames, 16);
    int records = 0;
    for (int i = 0; i < count; ++i) {
        if (frames[i].type != RIP_MSG_RECORD) {
            continue;
        }
        rip_record_message record = record_of(&frames[i]);
        CHECK_INT(record.step, records);
        CHECK_INT(record.arm_count, count_of(0.1f * (float)records));
        CHECK_INT(record.pendulum_count, count_of(3.0f));
        CHECK_INT(record.state, RIP_STATE_RUN);
        CHECK(record.voltage >= -RIP_MAX_VOLTAGE_V && record.voltage <= RIP_MAX_VOLTAGE_V);
        records++;
    }
    CHECK_INT(records, 3);
    host_uart_length = 0;
    command(&app, RIP_COMMAND_RECORD, 0);
    sample(&app, 3, 0.0f, 3.0f);
    count = sent_frames(frames, 16);
    for (int i = 0; i < count; ++i) {
        CHECK(frames[i].type != RIP_MSG_RECORD);
    }
}

static void test_app_excite_frame_is_answered_and_starts_at_step_0(void)
{
    static rip_app app;
    frame frames[8];
    start_app(&app);
    rip_excite_message request = prbs_request(6.0f, 20u, 1u);
    uint8_t body[RIP_EXCITE_BODY];
    rip_excite_pack(&request, body);
    host_uart_length = 0;
    send_to_app(&app, RIP_MSG_EXCITE, body, sizeof(body));
    CHECK_INT(sent_frames(frames, 8), 1);
    CHECK_INT(frames[0].type, RIP_MSG_STATUS);
    CHECK_INT(status_of(&frames[0]).accepted, 1);
    CHECK_INT(status_of(&frames[0]).state, RIP_STATE_RUN);
    host_uart_length = 0;
    sample(&app, 0, 0.0f, 3.0f);
    sent_frames(frames, 8);
    CHECK_INT(frames[0].type, RIP_MSG_ACTION);
    CHECK_NEAR(fabsf(action_of(&frames[0]).voltage), 6.0, 1e-5);
}

int main(void)
{
    RUN(test_crc16_check_value);
    RUN(test_cobs_known_encodings);
    RUN(test_every_message_type_round_trips);
    RUN(test_bad_frames_are_dropped_and_counted);
    RUN(test_angle_from_count_is_the_encoder_quantum);
    RUN(test_velocity_filter_starts_at_rest_and_tracks_a_ramp);
    RUN(test_observation_is_equation_16);
    RUN(test_clamp_and_pwm_mapping);
    RUN(test_state_machine);
    RUN(test_step_acts_only_in_run_and_latches_the_arm_limit);
    RUN(test_app_ready_command_and_lockstep_action);
    RUN(test_app_faults_on_deadline_and_link_loss);
    RUN(test_supervised_mode_needs_the_host_alive);
    RUN(test_app_boots_into_fault_after_a_watchdog_reset);
    RUN(test_reset_after_a_restart_rezeroes_the_encoders_and_no_other_reset_does);
    RUN(test_app_telemetry_rate_and_counters);
    RUN(test_app_records_every_step_with_the_counts_it_used);
    RUN(test_excitation_prbs_holds_plus_minus_the_clamped_amplitude_then_goes_idle);
    RUN(test_excitation_chirp_stays_within_its_amplitude_and_bad_requests_are_refused);
    RUN(test_excitation_centring_pulls_the_arm_back_within_the_clamp);
    RUN(test_an_arm_that_never_moves_under_half_the_supply_is_an_encoder_fault);
    RUN(test_excitation_keeps_the_arm_limit_fault);
    RUN(test_app_excite_frame_is_answered_and_starts_at_step_0);
    printf("core unit tests: %d checks, %d failures\n", unit_checks, unit_failures);
    return unit_failures;
}
