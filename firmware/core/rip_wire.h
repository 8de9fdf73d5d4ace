/* Little-endian field access, independent of the CPU's byte order and alignment: what the generated
 * rip_messages.h packs and unpacks message bodies with. Portable C99; implemented in rip_protocol.c. */
#ifndef RIP_WIRE_H
#define RIP_WIRE_H

#include <stdint.h>

void rip_put_u16(uint8_t *out, uint16_t value);
void rip_put_u32(uint8_t *out, uint32_t value);
void rip_put_f32(uint8_t *out, float value);
uint16_t rip_get_u16(const uint8_t *in);
uint32_t rip_get_u32(const uint8_t *in);
float rip_get_f32(const uint8_t *in);

#endif
