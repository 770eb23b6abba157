/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* COBS framing with a CRC-16 (link.h). */
#include "link.h"

#include <string.h>

#define CRC16_POLY 0x1021u
#define CRC16_INIT 0xFFFFu
#define COBS_BLOCK 0xFFu

uint16_t link_crc16(const uint8_t *data, uint32_t n)
{
    uint32_t crc = CRC16_INIT;
    for (uint32_t i = 0u; i < n; i++) {
        crc ^= (uint32_t)data[i] << 8;
        for (uint32_t bit = 0u; bit < 8u; bit++) {
            crc = ((crc & 0x8000u) != 0u) ? ((crc << 1) ^ CRC16_POLY) : (crc << 1);
            crc &= 0xFFFFu;
        }
    }
    return (uint16_t)crc;
}

/* COBS: every run of up to 254 non-zero bytes is prefixed by its length + 1. */
static uint32_t cobs_encode(const uint8_t *raw, uint32_t n, uint8_t *out)
{
    uint32_t code_at = 0u;
    uint32_t w = 1u;
    uint8_t code = 1u;
    for (uint32_t i = 0u; i < n; i++) {
        if (raw[i] == 0u) {
            out[code_at] = code;
            code_at = w;
            w++;
            code = 1u;
        } else {
            out[w] = raw[i];
            w++;
            code++;
            if (code == COBS_BLOCK) {
                out[code_at] = code;
                code_at = w;
                w++;
                code = 1u;
            }
        }
    }
    out[code_at] = code;
    return w;
}

/* The inverse; 0 when the input is not a valid encoding or does not fit `room`. */
static uint32_t cobs_decode(const uint8_t *in, uint32_t n, uint8_t *raw, uint32_t room)
{
    uint32_t r = 0u;
    uint32_t w = 0u;
    bool ok = true;
    while ((r < n) && ok) {
        uint32_t code = in[r];
        r++;
        if ((code == 0u) || ((r + code - 1u) > n)) {
            ok = false;
        } else {
            for (uint32_t i = 1u; (i < code) && ok; i++) {
                if ((w >= room) || (in[r] == 0u)) {
                    ok = false;
                } else {
                    raw[w] = in[r];
                    w++;
                    r++;
                }
            }
            if (ok && (code < COBS_BLOCK) && (r < n)) {
                if (w >= room) {
                    ok = false;
                } else {
                    raw[w] = 0u;
                    w++;
                }
            }
        }
    }
    return ok ? w : 0u;
}

uint32_t link_encode(uint8_t kind, uint16_t seq, const uint8_t *payload, uint32_t n, uint8_t *out)
{
    uint8_t raw[BALANCE_LINK_MAX_FRAME];
    uint32_t size = (n > BALANCE_LINK_MAX_PAYLOAD) ? BALANCE_LINK_MAX_PAYLOAD : n;
    raw[0] = kind;
    raw[1] = (uint8_t)(seq & 0xFFu);
    raw[2] = (uint8_t)((seq >> 8) & 0xFFu);
    if (size > 0u) {
        (void)memcpy(&raw[3], payload, size);
    }
    uint16_t crc = link_crc16(raw, size + 3u);
    raw[size + 3u] = (uint8_t)(crc & 0xFFu);
    raw[size + 4u] = (uint8_t)((crc >> 8) & 0xFFu);
    uint32_t w = cobs_encode(raw, size + BALANCE_LINK_OVERHEAD, out);
    out[w] = 0u;
    return w + 1u;
}

void link_rx_init(link_rx_t *rx)
{
    rx->used = 0u;
    rx->overflow = false;
    rx->bad = 0u;
}

static bool link_rx_frame(const link_rx_t *rx, link_frame_t *frame)
{
    uint8_t raw[BALANCE_LINK_MAX_FRAME];
    uint32_t n = cobs_decode(rx->buffer, rx->used, raw, sizeof raw);
    bool ok = n >= BALANCE_LINK_OVERHEAD;
    if (ok) {
        uint16_t crc = (uint16_t)((uint32_t)raw[n - 2u] | ((uint32_t)raw[n - 1u] << 8));
        uint32_t size = n - BALANCE_LINK_OVERHEAD;
        ok = (crc == link_crc16(raw, n - 2u)) && (size == balance_link_payload_size(raw[0]));
        if (ok) {
            frame->kind = raw[0];
            frame->seq = (uint16_t)((uint32_t)raw[1] | ((uint32_t)raw[2] << 8));
            frame->size = size;
            (void)memcpy(frame->payload, &raw[3], size);
        }
    }
    return ok;
}

bool link_rx_push(link_rx_t *rx, uint8_t byte, link_frame_t *frame)
{
    bool complete = false;
    if (byte == 0u) {
        if (rx->used > 0u) {
            complete = (!rx->overflow) && link_rx_frame(rx, frame);
            if (!complete) {
                rx->bad++;
            }
        }
        rx->used = 0u;
        rx->overflow = false;
    } else if (rx->used < sizeof rx->buffer) {
        rx->buffer[rx->used] = byte;
        rx->used++;
    } else {
        rx->overflow = true;
    }
    return complete;
}
