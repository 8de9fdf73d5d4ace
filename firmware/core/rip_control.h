/* The control core: encoder counts -> eq. 16 observation -> policy -> safety -> signed PWM.
 * Portable C99, no heap, no board dependencies. Plant and sensor constants come from the generated
 * rip_constants.h (python -m rip_torchrl.hil.constants), never typed here; the observation's layout and
 * the enumerations come from rip_messages.h (rip_torchrl/interface). */
#ifndef RIP_CONTROL_H
#define RIP_CONTROL_H

#include <stdbool.h>
#include <stdint.h>

#include "rip_constants.h"

/* States, faults, commands, modes and RIP_OBSERVATION_DIM: the generated protocol table. */
#include "rip_messages.h"

#include "rip_excitation.h"

/* Filtered finite difference, the same filter as rip_torchrl.plant.sensors.SensorModel:
 * v_k = a v_{k-1} + (1 - a) (angle_k - angle_{k-1}) / Ts, starting at rest on the first sample. */
typedef struct {
    float previous_angle[2];
    float velocity[2];
    bool primed;
} rip_velocity_filter;

typedef struct {
    uint16_t compare;  /* timer compare value, 0..max_compare */
    int8_t direction;  /* +1 toward +theta, -1 toward -theta, 0 coasting (motor off) */
} rip_pwm;

/* An arm encoder that reads nothing while the motor drives: |action| at least RIP_STALL_ACTION (half the
 * supply) for RIP_STALL_STEPS control steps (200 ms at 200 Hz) without the arm count changing. A connected
 * arm moves many counts in that time (seed_rip: a count in ~20 ms from rest at full voltage); an unplugged
 * encoder, a broken coupling or a blocked arm does not, and the policy would drive on blind. */
#define RIP_STALL_ACTION 0.5f
#define RIP_STALL_STEPS 40u

typedef struct {
    rip_state state;
    uint8_t faults;
    float previous_action;
    rip_velocity_filter filter;
    rip_exciter excitation; /* runs in RUN in place of the policy while its signal is set */
    int32_t stall_count;    /* the arm count when the current run of hard-driven steps began */
    uint32_t stall_steps;   /* consecutive steps with |action| >= RIP_STALL_ACTION and that count */
} rip_controller;

typedef struct {
    float observation[RIP_OBSERVATION_DIM];
    float action;   /* applied normalized action in [-1, 1], 0 outside RUN */
    float voltage;  /* applied voltage (V) */
    uint8_t new_faults;
} rip_step_output;

float rip_angle_from_count(int32_t count);
void rip_filter_reset(rip_velocity_filter *filter);
void rip_filter_update(rip_velocity_filter *filter, const float angle[2]);
void rip_build_observation(const float angle[2], const float velocity[2], float previous_action,
                           float observation[RIP_OBSERVATION_DIM]);
/* Clamp to [-1, 1]; the caller handles NaN. */
float rip_clamp_action(float action);
/* Voltage (V, clamped to +-max_voltage) -> compare value over a supply of supply_voltage (V). */
rip_pwm rip_pwm_from_voltage(float voltage, float supply_voltage, uint16_t max_compare);

void rip_controller_init(rip_controller *controller);
/* Apply a command (not MODE/PING/TELEMETRY/READY, which the app handles). Returns true if accepted. */
bool rip_controller_command(rip_controller *controller, rip_command command);
/* EXCITE from IDLE: RUN with the excitation in place of the policy until its duration ends (then IDLE).
 * Returns true if accepted (IDLE and valid parameters). */
bool rip_controller_excite(rip_controller *controller, const rip_excite_message *request);
/* Latch faults: state FAULT, motor off. Returns the bits that were not latched before. */
uint8_t rip_controller_raise(rip_controller *controller, uint8_t faults);
/* One control period from raw encoder counts. */
void rip_controller_step(rip_controller *controller, int32_t arm_count, int32_t pendulum_count,
                         rip_step_output *out);

#endif
