/* Serial protocol: COBS framing, CRC-16/CCITT-FALSE, versioned messages (firmware/PROTOCOL.md).
 * Portable C99, no heap. The message table is generated (rip_messages.h); the Python codec
 * (rip_torchrl/hil/protocol.py) is built from the same table and mirrors this file's framing. */
#ifndef RIP_PROTOCOL_H
#define RIP_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#include "rip_messages.h" /* generated from rip_torchrl/interface/messages.py: version, types, bodies */

/* version + type + body + CRC; bodies are at most RIP_MAX_BODY bytes (rip_messages.h). */
#define RIP_MAX_PAYLOAD (RIP_MAX_BODY + RIP_FRAME_OVERHEAD)
/* COBS adds one byte per 254 bytes (plus one); the delimiter is one more. */
#define RIP_MAX_ENCODED (RIP_MAX_PAYLOAD + RIP_MAX_PAYLOAD / 254u + 1u)
#define RIP_MAX_WIRE (RIP_MAX_ENCODED + 1u)

uint16_t rip_crc16(const uint8_t *data, size_t length);

/* COBS encode `length` bytes into `out` (room for length + length/254 + 1), no delimiter. Returns bytes written. */
size_t rip_cobs_encode(const uint8_t *data, size_t length, uint8_t *out);
/* COBS decode; returns decoded length, or 0 if the input is not valid COBS or exceeds `capacity`. */
size_t rip_cobs_decode(const uint8_t *data, size_t length, uint8_t *out, size_t capacity);

/* Whole wire frame (COBS(payload) + 0x00) for one message into `wire` (RIP_MAX_WIRE bytes).
 * Returns the frame length, 0 if body_length > RIP_MAX_BODY. */
size_t rip_frame_encode(uint8_t type, const uint8_t *body, size_t body_length, uint8_t *wire);

typedef struct {
    uint32_t frames_ok;
    uint32_t crc_errors;
    uint32_t truncated; /* invalid COBS, shorter than the header, or a body of the wrong size */
    uint32_t oversized; /* more than RIP_MAX_ENCODED bytes before a delimiter */
    uint32_t unknown;   /* unknown type or protocol version */
} rip_link_counters;

typedef struct {
    uint8_t encoded[RIP_MAX_ENCODED];
    size_t fill;
    int overflow;
    rip_link_counters counters;
    uint8_t type;
    uint8_t body[RIP_MAX_PAYLOAD];
    size_t body_length;
} rip_frame_decoder;

void rip_decoder_init(rip_frame_decoder *decoder);
/* Feed one received byte. Returns 1 when a valid frame ends with it: `type`, `body`, `body_length` hold it
 * until the next call. Invalid frames are dropped and counted. */
int rip_decoder_feed(rip_frame_decoder *decoder, uint8_t byte);

#endif
