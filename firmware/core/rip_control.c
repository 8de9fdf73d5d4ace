#include "rip_control.h"

#include <math.h>

#include "rip_policy.h"
#include "rip_trace.h"

/* The exported policy reads the observation the builder below writes. */
_Static_assert(RIP_POLICY_OBS_DIM == RIP_OBSERVATION_DIM,
               "rip_policy.h was exported for another observation width than rip_messages.h: re-export the policy");

float rip_angle_from_count(int32_t count)
{
    /* The simulator's encoder: angle = floor(angle / resolution) * resolution, in float32. */
    return (float)count * RIP_RESOLUTION_RAD;
}

void rip_filter_reset(rip_velocity_filter *filter)
{
    filter->previous_angle[0] = filter->previous_angle[1] = 0.0f;
    filter->velocity[0] = filter->velocity[1] = 0.0f;
    filter->primed = false;
}

void rip_filter_update(rip_velocity_filter *filter, const float angle[2])
{
    for (int axis = 0; axis < 2; ++axis) {
        if (filter->primed) {
            /* Same operation order as SensorModel.estimate_velocities, so float32 results match. */
            float difference = (angle[axis] - filter->previous_angle[axis]) / RIP_PERIOD_S;
            filter->velocity[axis] = RIP_VELOCITY_FILTER_A * filter->velocity[axis] + RIP_VELOCITY_FILTER_B * difference;
        } else {
            filter->velocity[axis] = 0.0f;
        }
        filter->previous_angle[axis] = angle[axis];
    }
    filter->primed = true;
}

void rip_build_observation(const float angle[2], const float velocity[2], float previous_action,
                           float observation[RIP_OBSERVATION_DIM])
{
    /* Every entry of the observation table is written here: a key added to the table fails this build. */
    _Static_assert(RIP_OBSERVATION_DIM == 7, "rip_build_observation writes 7 observation entries: "
                                             "update it for rip_torchrl/interface/observation.py");
    observation[RIP_OBSERVATION_SIN_ARM_ANGLE] = sinf(angle[0]);
    observation[RIP_OBSERVATION_COS_ARM_ANGLE] = cosf(angle[0]);
    observation[RIP_OBSERVATION_ARM_VELOCITY] = velocity[0];
    observation[RIP_OBSERVATION_SIN_PENDULUM_ANGLE] = sinf(angle[1]);
    observation[RIP_OBSERVATION_COS_PENDULUM_ANGLE] = cosf(angle[1]);
    observation[RIP_OBSERVATION_PENDULUM_VELOCITY] = velocity[1];
    observation[RIP_OBSERVATION_PREVIOUS_ACTION] = previous_action;
}

float rip_clamp_action(float action)
{
    if (action > 1.0f) {
        return 1.0f;
    }
    if (action < -1.0f) {
        return -1.0f;
    }
    return action;
}

rip_pwm rip_pwm_from_voltage(float voltage, float supply_voltage, uint16_t max_compare)
{
    rip_pwm pwm = {0, 0};
    if (!(voltage == voltage) || !(supply_voltage > 0.0f)) {
        return pwm;
    }
    if (voltage > RIP_MAX_VOLTAGE_V) {
        voltage = RIP_MAX_VOLTAGE_V;
    } else if (voltage < -RIP_MAX_VOLTAGE_V) {
        voltage = -RIP_MAX_VOLTAGE_V;
    }
    float duty = fabsf(voltage) / supply_voltage;
    if (duty > 1.0f) {
        duty = 1.0f;
    }
    pwm.compare = (uint16_t)(duty * (float)max_compare + 0.5f);
    pwm.direction = pwm.compare == 0 ? 0 : (voltage > 0.0f ? 1 : -1);
    return pwm;
}

void rip_controller_init(rip_controller *controller)
{
    controller->state = RIP_STATE_IDLE;
    controller->faults = 0;
    controller->previous_action = 0.0f;
    rip_filter_reset(&controller->filter);
    rip_excitation_stop(&controller->excitation);
    controller->stall_count = 0;
    controller->stall_steps = 0;
}

bool rip_controller_command(rip_controller *controller, rip_command command)
{
    switch (command) {
    case RIP_COMMAND_ARM:
        if (controller->state != RIP_STATE_IDLE) {
            return controller->state == RIP_STATE_RUN;
        }
        /* An episode starts like the simulator's: estimator at rest, no previous action. */
        rip_filter_reset(&controller->filter);
        controller->previous_action = 0.0f;
        controller->state = RIP_STATE_RUN;
        return true;
    case RIP_COMMAND_DISARM:
        if (controller->state == RIP_STATE_RUN) {
            controller->state = RIP_STATE_IDLE;
            rip_excitation_stop(&controller->excitation);
        }
        return controller->state == RIP_STATE_IDLE;
    case RIP_COMMAND_RESET:
        rip_controller_init(controller);
        return true;
    default:
        return false;
    }
}

bool rip_controller_excite(rip_controller *controller, const rip_excite_message *request)
{
    if (controller->state != RIP_STATE_IDLE || !rip_excitation_start(&controller->excitation, request)) {
        return false;
    }
    rip_filter_reset(&controller->filter);
    controller->previous_action = 0.0f;
    controller->state = RIP_STATE_RUN;
    return true;
}

uint8_t rip_controller_raise(rip_controller *controller, uint8_t faults)
{
    uint8_t fresh = (uint8_t)(faults & ~controller->faults);
    if (faults) {
        controller->faults |= faults;
        controller->state = RIP_STATE_FAULT;
        rip_excitation_stop(&controller->excitation);
    }
    return fresh;
}

/* ENCODER: the previous step drove hard (|action| >= RIP_STALL_ACTION) and the arm count has not moved for
 * RIP_STALL_STEPS such steps in a row. */
static uint8_t check_encoder(rip_controller *controller, int32_t arm_count)
{
    bool driven = controller->state == RIP_STATE_RUN && fabsf(controller->previous_action) >= RIP_STALL_ACTION;
    if (!driven || arm_count != controller->stall_count) {
        controller->stall_count = arm_count;
        controller->stall_steps = 0;
        return 0;
    }
    if (++controller->stall_steps < RIP_STALL_STEPS) {
        return 0;
    }
    return rip_controller_raise(controller, RIP_FAULT_ENCODER);
}

void rip_controller_step(rip_controller *controller, int32_t arm_count, int32_t pendulum_count,
                         rip_step_output *out)
{
    float angle[2] = {rip_angle_from_count(arm_count), rip_angle_from_count(pendulum_count)};
    rip_filter_update(&controller->filter, angle);
    rip_build_observation(angle, controller->filter.velocity, controller->previous_action, out->observation);
    out->new_faults = 0;
    out->action = 0.0f;
    if (controller->state == RIP_STATE_RUN && fabsf(angle[0]) > RIP_ARM_LIMIT_RAD) {
        out->new_faults |= rip_controller_raise(controller, RIP_FAULT_ARM_LIMIT);
    }
    out->new_faults |= check_encoder(controller, arm_count);
    if (controller->state == RIP_STATE_RUN && controller->excitation.signal != 0) {
        if (rip_excitation_running(&controller->excitation)) {
            out->action = rip_excitation_next(&controller->excitation, angle[0], controller->filter.velocity[0]);
        } else { /* the excitation has ended: back to IDLE, motor off */
            rip_excitation_stop(&controller->excitation);
            controller->state = RIP_STATE_IDLE;
        }
    } else if (controller->state == RIP_STATE_RUN) {
        rip_trace_policy_begin();
        float action = rip_policy_act(out->observation);
        rip_trace_policy_end();
        if (isfinite(action)) {
            out->action = rip_clamp_action(action);
        } else {
            out->new_faults |= rip_controller_raise(controller, RIP_FAULT_POLICY);
        }
    }
    controller->previous_action = out->action;
    out->voltage = out->action * RIP_MAX_VOLTAGE_V;
}
