/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* The serial link's framing (derive/contract.py LINK_FRAMES): a frame is [kind u8][seq u16]
 * [payload][crc u16], little-endian, with CRC-16/CCITT-FALSE (polynomial 0x1021, initial
 * 0xFFFF) over everything before the CRC, COBS-encoded and ended by one 0x00 byte. The
 * payloads are balance_link.h's (generated). Board files use it; it touches no hardware. */
#ifndef BALANCE_LINK_FRAMING_H
#define BALANCE_LINK_FRAMING_H

#include <stdbool.h>
#include <stdint.h>

#include "balance_link.h"

uint16_t link_crc16(const uint8_t *data, uint32_t n);
/* One frame, encoded and delimited, into out (at least BALANCE_LINK_MAX_ENCODED bytes);
 * its length. */
uint32_t link_encode(uint8_t kind, uint16_t seq, const uint8_t *payload, uint32_t n, uint8_t *out);

typedef struct {
    uint8_t kind;
    uint16_t seq;
    uint32_t size;                          /* payload bytes */
    uint8_t payload[BALANCE_LINK_MAX_PAYLOAD];
} link_frame_t;

/* The receiver: bytes in, whole frames out. A frame that is too long, badly encoded, has a
 * bad CRC or a payload of the wrong size for its kind is dropped and counted in `bad`. */
typedef struct {
    uint8_t buffer[BALANCE_LINK_MAX_ENCODED];
    uint32_t used;
    bool overflow;
    uint32_t bad;
} link_rx_t;

void link_rx_init(link_rx_t *rx);
/* Feed one byte; true when it completed a valid frame, now in *frame. */
bool link_rx_push(link_rx_t *rx, uint8_t byte, link_frame_t *frame);

#endif
