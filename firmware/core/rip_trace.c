#include "rip_trace.h"

#include <stdint.h>

/* Their own unit, so rip_control.c (the policy's begin / end) and rip_app.c (the step's) both call into it
 * and neither depends on the other. Distinct stores keep the compiler from merging the functions into one
 * address. */
volatile uint8_t rip_trace_point;
__attribute__((noinline)) void rip_trace_step_begin(void) { rip_trace_point = 1; }
__attribute__((noinline)) void rip_trace_step_end(void) { rip_trace_point = 2; }
__attribute__((noinline)) void rip_trace_policy_begin(void) { rip_trace_point = 3; }
__attribute__((noinline)) void rip_trace_policy_end(void) { rip_trace_point = 4; }
