/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* The live parameter table's second buffer. balance_step reads the active table, which
 * is the controller state's (balance_params_t, generated from the design's tunables); the
 * link's param_set frames write a staged copy, each value checked against its bounds and
 * the whole staged table against the CRC the host sent; main.c swaps it in at the start of
 * a tick, whole, between two balance_step calls. */
#ifndef BALANCE_PARAMS_H
#define BALANCE_PARAMS_H

#include <stdbool.h>
#include <stdint.h>

#include "balance.h"

/* CRC-16/CCITT-FALSE over the table's values, float32 little-endian, in index order. */
uint16_t params_table_crc(const balance_params_t *p);
/* The table balance_step reads (main.c's supervisor state): read by params_read, copied to
 * the staged one before the first write. */
void params_attach(const balance_params_t *active);
/* A param_set: BALANCE_PARAM_RESULT_STAGED, or why it was refused (nothing staged). */
uint8_t params_write(uint8_t index, float value, uint16_t table_crc);
/* A param_get: the value from the next tick on (the staged table's, else the active
 * one's) and its bounds; BALANCE_PARAM_RESULT_READ or _UNKNOWN. */
uint8_t params_read(uint8_t index, float *value, float *lo, float *hi);
/* At a tick boundary: the staged table becomes the active one; true when it did. */
bool params_commit(balance_params_t *active);
uint16_t params_refusals(void);
/* The CRC of the table that is staged, or of the active one if nothing is. */
uint16_t params_pending_crc(void);

#endif
