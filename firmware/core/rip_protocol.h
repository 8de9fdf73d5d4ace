/* Serial protocol: COBS framing, CRC-16/CCITT-FALSE, versioned messages (firmware/PROTOCOL.md).
 * Portable C99, no heap. The Python codec (rip_torchrl/hil/protocol.py) mirrors this file. */
#ifndef RIP_PROTOCOL_H
#define RIP_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#define RIP_PROTOCOL_VERSION 2u /* 2: COMMAND READY, fault RESTART */
/* version + type + body + CRC; bodies are at most RIP_MAX_BODY bytes. */
#define RIP_MAX_BODY 56u
#define RIP_FRAME_OVERHEAD 4u
#define RIP_MAX_PAYLOAD (RIP_MAX_BODY + RIP_FRAME_OVERHEAD)
/* COBS adds one byte per 254 bytes (plus one); the delimiter is one more. */
#define RIP_MAX_ENCODED (RIP_MAX_PAYLOAD + RIP_MAX_PAYLOAD / 254u + 1u)
#define RIP_MAX_WIRE (RIP_MAX_ENCODED + 1u)

enum rip_message_type {
    RIP_MSG_READY = 0x01,     /* firmware -> host, once at boot */
    RIP_MSG_SENSOR = 0x02,    /* host -> firmware: encoder counts of one control period (HIL mode) */
    RIP_MSG_ACTION = 0x03,    /* firmware -> host: the action for that sample */
    RIP_MSG_TELEMETRY = 0x04, /* firmware -> host: observation, action, state, step cost */
    RIP_MSG_COMMAND = 0x05,   /* host -> firmware: arm/disarm/reset/mode/ping/telemetry rate */
    RIP_MSG_STATUS = 0x06,    /* firmware -> host: reply to every command */
    RIP_MSG_FAULT = 0x07      /* firmware -> host: a fault was latched */
};

/* Body sizes in bytes, fixed per type; a frame of another size is dropped as truncated. */
#define RIP_READY_BODY 20u
#define RIP_SENSOR_BODY 12u
#define RIP_ACTION_BODY 16u
#define RIP_TELEMETRY_BODY 50u
#define RIP_COMMAND_BODY 2u
#define RIP_STATUS_BODY 24u
#define RIP_FAULT_BODY 9u

uint16_t rip_crc16(const uint8_t *data, size_t length);

/* COBS encode `length` bytes into `out` (room for length + length/254 + 1), no delimiter. Returns bytes written. */
size_t rip_cobs_encode(const uint8_t *data, size_t length, uint8_t *out);
/* COBS decode; returns decoded length, or 0 if the input is not valid COBS or exceeds `capacity`. */
size_t rip_cobs_decode(const uint8_t *data, size_t length, uint8_t *out, size_t capacity);

/* Whole wire frame (COBS(payload) + 0x00) for one message into `wire` (RIP_MAX_WIRE bytes).
 * Returns the frame length, 0 if body_length > RIP_MAX_BODY. */
size_t rip_frame_encode(uint8_t type, const uint8_t *body, size_t body_length, uint8_t *wire);

/* Expected body size of a message type, 0 for an unknown type. */
size_t rip_body_size(uint8_t type);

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

/* Little-endian field access, independent of the CPU's byte order and alignment. */
void rip_put_u16(uint8_t *out, uint16_t value);
void rip_put_u32(uint8_t *out, uint32_t value);
void rip_put_f32(uint8_t *out, float value);
uint16_t rip_get_u16(const uint8_t *in);
uint32_t rip_get_u32(const uint8_t *in);
float rip_get_f32(const uint8_t *in);

#endif
