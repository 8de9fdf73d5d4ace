#include "rip_protocol.h"

#include <string.h>

/* CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor. Four bits per table lookup:
 * the bitwise loop cost ~2,500 instructions per telemetry frame, a tenth of the control step's budget. */
#define RIP_CRC_BIT(c) ((((c) & 0x8000u) ? ((c) << 1) ^ 0x1021u : (c) << 1) & 0xFFFFu)
#define RIP_CRC_NIBBLE(n) (uint16_t) RIP_CRC_BIT(RIP_CRC_BIT(RIP_CRC_BIT(RIP_CRC_BIT((unsigned)(n) << 12))))
static const uint16_t crc16_nibble_table[16] = {
    RIP_CRC_NIBBLE(0),  RIP_CRC_NIBBLE(1),  RIP_CRC_NIBBLE(2),  RIP_CRC_NIBBLE(3),
    RIP_CRC_NIBBLE(4),  RIP_CRC_NIBBLE(5),  RIP_CRC_NIBBLE(6),  RIP_CRC_NIBBLE(7),
    RIP_CRC_NIBBLE(8),  RIP_CRC_NIBBLE(9),  RIP_CRC_NIBBLE(10), RIP_CRC_NIBBLE(11),
    RIP_CRC_NIBBLE(12), RIP_CRC_NIBBLE(13), RIP_CRC_NIBBLE(14), RIP_CRC_NIBBLE(15),
};

uint16_t rip_crc16(const uint8_t *data, size_t length)
{
    uint16_t crc = 0xFFFFu;
    for (size_t i = 0; i < length; ++i) {
        crc = (uint16_t)((crc << 4) ^ crc16_nibble_table[(crc >> 12) ^ (data[i] >> 4)]);
        crc = (uint16_t)((crc << 4) ^ crc16_nibble_table[(crc >> 12) ^ (data[i] & 0x0Fu)]);
    }
    return crc;
}

size_t rip_cobs_encode(const uint8_t *data, size_t length, uint8_t *out)
{
    size_t code_index = 0;
    size_t write = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < length; ++i) {
        if (data[i] == 0) {
            out[code_index] = code;
            code_index = write++;
            code = 1;
            continue;
        }
        out[write++] = data[i];
        if (++code == 0xFF) {
            out[code_index] = code;
            code_index = write++;
            code = 1;
        }
    }
    out[code_index] = code;
    return write;
}

size_t rip_cobs_decode(const uint8_t *data, size_t length, uint8_t *out, size_t capacity)
{
    size_t read = 0;
    size_t write = 0;
    while (read < length) {
        uint8_t code = data[read++];
        if (code == 0 || read + code - 1u > length) {
            return 0;
        }
        for (uint8_t i = 1; i < code; ++i) {
            if (data[read] == 0 || write >= capacity) {
                return 0;
            }
            out[write++] = data[read++];
        }
        /* A block shorter than 254 data bytes ends with an implicit zero, except the last one. */
        if (code != 0xFF && read < length) {
            if (write >= capacity) {
                return 0;
            }
            out[write++] = 0;
        }
    }
    return write;
}

size_t rip_frame_encode(uint8_t type, const uint8_t *body, size_t body_length, uint8_t *wire)
{
    uint8_t payload[RIP_MAX_PAYLOAD];
    if (body_length > RIP_MAX_BODY) {
        return 0;
    }
    payload[0] = RIP_PROTOCOL_VERSION;
    payload[1] = type;
    if (body_length) {
        memcpy(payload + 2, body, body_length);
    }
    rip_put_u16(payload + 2 + body_length, rip_crc16(payload, 2 + body_length));
    size_t encoded = rip_cobs_encode(payload, body_length + RIP_FRAME_OVERHEAD, wire);
    wire[encoded] = 0;
    return encoded + 1;
}

void rip_decoder_init(rip_frame_decoder *decoder)
{
    memset(decoder, 0, sizeof(*decoder));
}

static int finish_frame(rip_frame_decoder *decoder)
{
    uint8_t payload[RIP_MAX_PAYLOAD];
    rip_link_counters *counters = &decoder->counters;
    size_t length = rip_cobs_decode(decoder->encoded, decoder->fill, payload, sizeof(payload));
    if (length < RIP_FRAME_OVERHEAD) {
        counters->truncated++;
        return 0;
    }
    size_t body_length = length - RIP_FRAME_OVERHEAD;
    if (rip_get_u16(payload + length - 2) != rip_crc16(payload, length - 2)) {
        counters->crc_errors++;
        return 0;
    }
    size_t expected = rip_body_size(payload[1]);
    if (payload[0] != RIP_PROTOCOL_VERSION || expected == 0) {
        counters->unknown++;
        return 0;
    }
    if (body_length != expected) {
        counters->truncated++;
        return 0;
    }
    decoder->type = payload[1];
    memcpy(decoder->body, payload + 2, body_length);
    decoder->body_length = body_length;
    counters->frames_ok++;
    return 1;
}

int rip_decoder_feed(rip_frame_decoder *decoder, uint8_t byte)
{
    if (byte != 0) {
        if (decoder->fill < sizeof(decoder->encoded)) {
            decoder->encoded[decoder->fill++] = byte;
        } else {
            decoder->overflow = 1;
        }
        return 0;
    }
    int accepted = 0;
    if (decoder->overflow) {
        decoder->counters.oversized++;
    } else if (decoder->fill > 0) {
        accepted = finish_frame(decoder);
    }
    /* An empty frame (two delimiters in a row) is a resynchronisation, not an error. */
    decoder->fill = 0;
    decoder->overflow = 0;
    return accepted;
}

void rip_put_u16(uint8_t *out, uint16_t value)
{
    out[0] = (uint8_t)value;
    out[1] = (uint8_t)(value >> 8);
}

void rip_put_u32(uint8_t *out, uint32_t value)
{
    for (int i = 0; i < 4; ++i) {
        out[i] = (uint8_t)(value >> (8 * i));
    }
}

void rip_put_f32(uint8_t *out, float value)
{
    uint32_t bits;
    memcpy(&bits, &value, sizeof(bits));
    rip_put_u32(out, bits);
}

uint16_t rip_get_u16(const uint8_t *in)
{
    return (uint16_t)(in[0] | (in[1] << 8));
}

uint32_t rip_get_u32(const uint8_t *in)
{
    return (uint32_t)in[0] | ((uint32_t)in[1] << 8) | ((uint32_t)in[2] << 16) | ((uint32_t)in[3] << 24);
}

float rip_get_f32(const uint8_t *in)
{
    uint32_t bits = rip_get_u32(in);
    float value;
    memcpy(&value, &bits, sizeof(value));
    return value;
}
