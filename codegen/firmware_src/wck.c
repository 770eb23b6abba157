/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* The wCK servo protocol (wck.h). */
#include "wck.h"

uint8_t wck_checksum(const uint8_t *data, uint32_t n)
{
    uint32_t x = 0u;
    for (uint32_t i = 0u; i < n; i++) {
        x ^= data[i];
    }
    return (uint8_t)(x & 0x7Fu);
}

void wck_position_command(uint8_t id, uint8_t torque_level, uint8_t position, uint8_t *out)
{
    uint32_t level = torque_level;
    uint32_t servo = id;
    if (level > WCK_TORQUE_LEVEL_MAX) {
        level = WCK_TORQUE_LEVEL_MAX;
    }
    if (servo > WCK_ID_MAX) {
        servo = WCK_ID_MAX;
    }
    out[0] = WCK_HEADER;
    out[1] = (uint8_t)((level << 5) | servo);
    out[2] = (position > WCK_POSITION_MAX) ? (uint8_t)WCK_POSITION_MAX : position;
    out[3] = wck_checksum(&out[1], 2u);
}

bool wck_reply(const uint8_t *reply, uint8_t *load, uint8_t *position)
{
    bool ok = reply[1] <= WCK_POSITION_MAX;
    if (ok) {
        *load = reply[0];
        *position = reply[1];
    }
    return ok;
}

uint8_t wck_position_count(float angle, float resolution, uint8_t centre)
{
    float count = (float)centre + (angle / resolution);
    uint8_t out;
    if (!(count > 0.0f)) {
        out = 0u;
    } else if (count >= (float)WCK_POSITION_MAX) {
        out = (uint8_t)WCK_POSITION_MAX;
    } else {
        out = (uint8_t)(uint32_t)(count + 0.5f);
    }
    return out;
}
