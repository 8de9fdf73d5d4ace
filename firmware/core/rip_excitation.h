/* Excitation for system identification (COMMAND EXCITE, firmware/PROTOCOL.md): a PRBS or a chirp voltage for
 * a bounded number of control steps, plus an optional weak PD on the arm's own angle: open loop, a PRBS
 * random-walks the arm out of its travel within seconds (seed_rip at 3 V: 8.9 rad in 10 s), and a recording
 * holds the total voltage, so the centring does not bias a fit. Portable C99, no heap. The controller runs
 * it in place of the policy, with the arm-limit check unchanged. */
#ifndef RIP_EXCITATION_H
#define RIP_EXCITATION_H

#include <stdbool.h>
#include <stdint.h>

#include "rip_constants.h"
#include "rip_messages.h"

/* The firmware's own bounds, whatever the host asks: half the supply for signal and centring together (the
 * arm-limit fault is the last guard) and 60 s at 200 Hz. */
#define RIP_EXCITATION_MAX_FRACTION 0.5f
#define RIP_EXCITATION_MAX_STEPS 12000u

typedef struct {
    uint8_t signal;     /* a rip_excitation (RIP_EXCITATION_*), 0 when none runs */
    float amplitude;    /* normalized action, <= RIP_EXCITATION_MAX_FRACTION */
    uint32_t remaining; /* steps left */
    uint32_t duration;
    uint32_t elapsed;
    uint16_t hold_steps;
    uint32_t shift_register; /* PRBS: 31-bit LFSR, x^31 + x^28 + 1 */
    float level;             /* PRBS: the bit being held, +-1 */
    float start_hz, stop_hz; /* CHIRP */
    float phase;             /* CHIRP: rad */
    float centring_per_rad;  /* normalized action per rad of arm angle */
    float centring_s_per_rad; /* normalized action per rad/s of arm velocity */
} rip_exciter;

/* Validate and start from an EXCITE request; false (nothing starts) if a parameter is out of range. The
 * amplitude is clamped, not refused. */
bool rip_excitation_start(rip_exciter *excitation, const rip_excite_message *request);
/* The next normalized action, one per control period, from the arm's measured angle (rad) and filtered
 * velocity (rad/s); `remaining` is 0 after the last one. */
float rip_excitation_next(rip_exciter *excitation, float arm_angle, float arm_velocity);
void rip_excitation_stop(rip_exciter *excitation);
static inline bool rip_excitation_running(const rip_exciter *excitation) { return excitation->remaining > 0; }

#endif
