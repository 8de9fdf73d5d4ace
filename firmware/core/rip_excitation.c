#include "rip_excitation.h"

#include <math.h>

#define RIP_TWO_PI 6.28318530718f

bool rip_excitation_start(rip_exciter *excitation, const rip_excite_message *request)
{
    float nyquist_hz = 0.5f / RIP_PERIOD_S;
    bool valid = isfinite(request->amplitude) && request->amplitude >= 0.0f && request->duration_steps >= 1u &&
                 request->duration_steps <= RIP_EXCITATION_MAX_STEPS && isfinite(request->centring_v_per_rad) &&
                 request->centring_v_per_rad >= 0.0f && isfinite(request->centring_v_s_per_rad) &&
                 request->centring_v_s_per_rad >= 0.0f;
    if (request->signal == RIP_EXCITATION_PRBS) {
        valid = valid && request->hold_steps >= 1u;
    } else if (request->signal == RIP_EXCITATION_CHIRP) {
        valid = valid && isfinite(request->start_hz) && isfinite(request->stop_hz) && request->start_hz > 0.0f &&
                request->stop_hz > 0.0f && request->start_hz <= nyquist_hz && request->stop_hz <= nyquist_hz;
    } else {
        valid = false;
    }
    if (!valid) {
        return false;
    }
    float amplitude = request->amplitude / RIP_MAX_VOLTAGE_V;
    excitation->signal = request->signal;
    excitation->amplitude = amplitude > RIP_EXCITATION_MAX_FRACTION ? RIP_EXCITATION_MAX_FRACTION : amplitude;
    excitation->duration = request->duration_steps;
    excitation->remaining = request->duration_steps;
    excitation->elapsed = 0;
    excitation->hold_steps = request->hold_steps;
    /* A small seed would leave the register's top bits zero, a run of one level for ~30 steps: spread it. */
    uint32_t spread = (request->seed * 0x9E3779B1u) & 0x7FFFFFFFu;
    excitation->shift_register = spread ? spread : 1u;
    excitation->level = 1.0f;
    excitation->start_hz = request->start_hz;
    excitation->stop_hz = request->stop_hz;
    excitation->phase = 0.0f;
    excitation->centring_per_rad = request->centring_v_per_rad / RIP_MAX_VOLTAGE_V;
    excitation->centring_s_per_rad = request->centring_v_s_per_rad / RIP_MAX_VOLTAGE_V;
    return true;
}

static float next_prbs_level(rip_exciter *excitation)
{
    uint32_t state = excitation->shift_register;
    uint32_t bit = ((state >> 30) ^ (state >> 27)) & 1u;
    excitation->shift_register = ((state << 1) | bit) & 0x7FFFFFFFu;
    return bit ? 1.0f : -1.0f;
}

float rip_excitation_next(rip_exciter *excitation, float arm_angle, float arm_velocity)
{
    if (!rip_excitation_running(excitation)) {
        return 0.0f;
    }
    float action;
    if (excitation->signal == RIP_EXCITATION_PRBS) {
        if (excitation->elapsed % excitation->hold_steps == 0u) {
            excitation->level = next_prbs_level(excitation);
        }
        action = excitation->amplitude * excitation->level;
    } else {
        /* Linear sweep: f(t) = f0 + (f1 - f0) t / T, phase the integral of 2 pi f. */
        action = excitation->amplitude * sinf(excitation->phase);
        float progress = (float)excitation->elapsed / (float)excitation->duration;
        float frequency = excitation->start_hz + (excitation->stop_hz - excitation->start_hz) * progress;
        /* The step is at most pi (f <= half the control rate): one wrap keeps the phase in [0, 2 pi). */
        excitation->phase += RIP_TWO_PI * frequency * RIP_PERIOD_S;
        if (excitation->phase >= RIP_TWO_PI) {
            excitation->phase -= RIP_TWO_PI;
        }
    }
    excitation->elapsed++;
    excitation->remaining--;
    action -= excitation->centring_per_rad * arm_angle + excitation->centring_s_per_rad * arm_velocity;
    if (action > RIP_EXCITATION_MAX_FRACTION) {
        action = RIP_EXCITATION_MAX_FRACTION;
    } else if (action < -RIP_EXCITATION_MAX_FRACTION) {
        action = -RIP_EXCITATION_MAX_FRACTION;
    }
    return action;
}

void rip_excitation_stop(rip_exciter *excitation)
{
    excitation->remaining = 0;
    excitation->signal = 0;
}
