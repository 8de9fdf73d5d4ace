/* Protocol fuzz: random and mutated frames into the firmware's decoder. Checks that it never accepts a
 * frame whose CRC (recomputed here by an independent table-driven CRC) is wrong, that every accepted frame
 * is the canonical encoding of a known message, and that every other frame is counted exactly once.
 *   fuzz [frames] [seed]      exit status 0 if all invariants hold */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "rip_protocol.h"

static uint32_t rng_state;

static uint32_t next_random(void)
{
    /* xorshift32: reproducible from the seed on every target. */
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 17;
    rng_state ^= rng_state << 5;
    return rng_state;
}

static uint16_t crc_table[256];

static void build_crc_table(void)
{
    for (unsigned byte = 0; byte < 256; ++byte) {
        uint16_t crc = (uint16_t)(byte << 8);
        for (int bit = 0; bit < 8; ++bit) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
        crc_table[byte] = crc;
    }
}

static uint16_t reference_crc(const uint8_t *data, size_t length)
{
    uint16_t crc = 0xFFFFu;
    for (size_t i = 0; i < length; ++i) {
        crc = (uint16_t)((crc << 8) ^ crc_table[((crc >> 8) ^ data[i]) & 0xFFu]);
    }
    return crc;
}

static size_t valid_frame(uint8_t *wire)
{
    static const uint8_t types[] = {RIP_MSG_READY, RIP_MSG_SENSOR, RIP_MSG_ACTION, RIP_MSG_TELEMETRY,
                                    RIP_MSG_COMMAND, RIP_MSG_STATUS, RIP_MSG_FAULT};
    uint8_t type = types[next_random() % sizeof(types)];
    uint8_t body[RIP_MAX_BODY];
    size_t length = rip_body_size(type);
    for (size_t i = 0; i < length; ++i) {
        /* Zeros are frequent so COBS has work to do. */
        body[i] = (next_random() % 4 == 0) ? 0 : (uint8_t)next_random();
    }
    return rip_frame_encode(type, body, length, wire);
}

/* One mutated or random frame without its delimiter; returns its length (0 = empty, nothing to feed). */
static size_t fuzz_frame(uint8_t *frame, size_t capacity)
{
    uint8_t wire[RIP_MAX_WIRE];
    size_t length = valid_frame(wire) - 1; /* drop the delimiter */
    switch (next_random() % 8) {
    case 0: /* random bytes of random length, up to twice the maximum */
        length = 1 + next_random() % (2 * RIP_MAX_ENCODED);
        for (size_t i = 0; i < length; ++i) {
            wire[i % sizeof(wire)] = (uint8_t)(1 + next_random() % 255);
        }
        if (length > sizeof(wire)) {
            length = sizeof(wire);
        }
        break;
    case 1: /* flip 1-3 bits */
        for (int flips = 1 + (int)(next_random() % 3); flips > 0; --flips) {
            wire[next_random() % length] ^= (uint8_t)(1u << (next_random() % 8));
        }
        break;
    case 2: /* truncate */
        length = next_random() % length;
        break;
    case 3: /* replace one byte */
        wire[next_random() % length] = (uint8_t)next_random();
        break;
    case 4: /* duplicate a stretch: oversized or a wrong body size */
        if (length < sizeof(wire) - 8) {
            memmove(wire + length, wire, 8);
            length += 8;
        }
        break;
    case 5: /* unchanged: must be accepted */
        break;
    case 6: /* well formed with a valid CRC, but a random type or protocol version */
    {
        uint8_t payload[RIP_MAX_PAYLOAD];
        size_t body_length = next_random() % (RIP_MAX_BODY + 1);
        payload[0] = (next_random() % 2) ? (uint8_t)next_random() : RIP_PROTOCOL_VERSION;
        payload[1] = (uint8_t)next_random();
        for (size_t i = 0; i < body_length; ++i) {
            payload[2 + i] = (uint8_t)next_random();
        }
        uint16_t crc = reference_crc(payload, body_length + 2);
        payload[body_length + 2] = (uint8_t)crc;
        payload[body_length + 3] = (uint8_t)(crc >> 8);
        length = rip_cobs_encode(payload, body_length + RIP_FRAME_OVERHEAD, wire);
        break;
    }
    default: /* swap two bytes */
    {
        size_t a = next_random() % length, b = next_random() % length;
        uint8_t saved = wire[a];
        wire[a] = wire[b];
        wire[b] = saved;
        break;
    }
    }
    /* A zero inside splits the frame on the wire; keep the first part, as a receiver would see it. */
    for (size_t i = 0; i < length; ++i) {
        if (wire[i] == 0) {
            length = i;
            break;
        }
    }
    if (length > capacity) {
        length = capacity;
    }
    memcpy(frame, wire, length);
    return length;
}

int main(int argc, char **argv)
{
    long frames = argc > 1 ? atol(argv[1]) : 200000;
    rng_state = argc > 2 ? (uint32_t)strtoul(argv[2], NULL, 10) : 12345u;
    if (rng_state == 0) {
        rng_state = 1;
    }
    build_crc_table();
    rip_frame_decoder decoder;
    rip_decoder_init(&decoder);
    long fed = 0, accepted = 0, bad_crc_accepted = 0, non_canonical = 0;
    for (long n = 0; n < frames; ++n) {
        uint8_t frame[2 * RIP_MAX_WIRE];
        size_t length = fuzz_frame(frame, sizeof(frame));
        if (length == 0) {
            continue;
        }
        fed++;
        for (size_t i = 0; i < length; ++i) {
            if (rip_decoder_feed(&decoder, frame[i])) {
                printf("FAIL: a frame was accepted before its delimiter\n");
                return 1;
            }
        }
        if (!rip_decoder_feed(&decoder, 0)) {
            continue;
        }
        accepted++;
        uint8_t payload[RIP_MAX_PAYLOAD];
        payload[0] = RIP_PROTOCOL_VERSION;
        payload[1] = decoder.type;
        memcpy(payload + 2, decoder.body, decoder.body_length);
        size_t payload_length = decoder.body_length + 2;
        uint8_t raw[2 * RIP_MAX_WIRE];
        size_t raw_length = rip_cobs_decode(frame, length, raw, sizeof(raw));
        if (raw_length != payload_length + 2 || memcmp(raw, payload, payload_length) != 0 ||
            (uint16_t)(raw[payload_length] | (raw[payload_length + 1] << 8)) != reference_crc(payload, payload_length)) {
            bad_crc_accepted++;
        }
        uint8_t canonical[RIP_MAX_WIRE];
        size_t canonical_length = rip_frame_encode(decoder.type, decoder.body, decoder.body_length, canonical);
        if (canonical_length != length + 1 || memcmp(canonical, frame, length) != 0) {
            non_canonical++;
        }
    }
    const rip_link_counters *c = &decoder.counters;
    long counted = (long)c->frames_ok + c->crc_errors + c->truncated + c->oversized + c->unknown;
    printf("fuzz: %ld frames fed, %ld accepted, %lu crc errors, %lu truncated, %lu oversized, %lu unknown, "
           "%ld accepted with a bad CRC, %ld accepted but not canonical\n",
           fed, accepted, (unsigned long)c->crc_errors, (unsigned long)c->truncated, (unsigned long)c->oversized,
           (unsigned long)c->unknown, bad_crc_accepted, non_canonical);
    int ok = bad_crc_accepted == 0 && non_canonical == 0 && counted == fed && (long)c->frames_ok == accepted;
    return ok ? 0 : 1;
}
