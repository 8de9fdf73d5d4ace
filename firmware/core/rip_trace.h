/* Trace points: empty functions at the start and end of the measured code, found by address by the
 * instruction-counting TCG plugin (firmware/tools/insn_count.c). Each costs a call and a store. */
#ifndef RIP_TRACE_H
#define RIP_TRACE_H

void rip_trace_step_begin(void);
void rip_trace_step_end(void);
void rip_trace_policy_begin(void);
void rip_trace_policy_end(void);

#endif
