/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* The live parameter table's double buffer (params.h). */
#include "params.h"

#include "balance_link.h"
#include "link.h"

static const balance_params_t *active_table;
static balance_params_t staged;
static bool pending;
static uint16_t refused;

uint16_t params_table_crc(const balance_params_t *p)
{
    uint8_t bytes[4u * BALANCE_PARAM_COUNT];
    for (uint32_t i = 0u; i < BALANCE_PARAM_COUNT; i++) {
        union {
            float f;
            uint32_t u;
        } bits;
        bits.f = (float)balance_param_get(p, i);
        for (uint32_t b = 0u; b < 4u; b++) {
            bytes[(4u * i) + b] = (uint8_t)((bits.u >> (8u * b)) & 0xFFu);
        }
    }
    return link_crc16(bytes, sizeof bytes);
}

void params_attach(const balance_params_t *active)
{
    active_table = active;
    pending = false;
}

static void refuse(void)
{
    if (refused < 0xFFFFu) {
        refused++;
    }
}

uint8_t params_write(uint8_t index, float value, uint16_t table_crc)
{
    uint8_t result = BALANCE_PARAM_RESULT_STAGED;
    balance_params_t candidate = pending ? staged : *active_table;
    if ((uint32_t)index >= BALANCE_PARAM_COUNT) {
        result = BALANCE_PARAM_RESULT_UNKNOWN;
    } else if (!balance_param_set(&candidate, index, (balance_real_t)value)) {
        result = BALANCE_PARAM_RESULT_OUT_OF_BOUNDS;
    } else if (params_table_crc(&candidate) != table_crc) {
        result = BALANCE_PARAM_RESULT_BAD_CRC;
    } else {
        staged = candidate;
        pending = true;
    }
    if (result != BALANCE_PARAM_RESULT_STAGED) {
        refuse();
    }
    return result;
}

uint8_t params_read(uint8_t index, float *value, float *lo, float *hi)
{
    uint8_t result = BALANCE_PARAM_RESULT_UNKNOWN;
    balance_real_t low = 0.0f;
    balance_real_t high = 0.0f;
    *value = 0.0f;
    if ((uint32_t)index < BALANCE_PARAM_COUNT) {
        balance_param_bounds(index, &low, &high);
        *value = (float)balance_param_get(pending ? &staged : active_table, index);
        result = BALANCE_PARAM_RESULT_READ;
    }
    *lo = (float)low;
    *hi = (float)high;
    return result;
}

bool params_commit(balance_params_t *active)
{
    bool swap = pending;
    if (swap) {
        *active = staged;
        pending = false;
    }
    return swap;
}

uint16_t params_refusals(void)
{
    return refused;
}

uint16_t params_pending_crc(void)
{
    return params_table_crc(pending ? &staged : active_table);
}
