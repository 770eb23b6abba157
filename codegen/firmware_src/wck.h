/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* RoboBuilder's wCK servo protocol (wCK series User's Manual v1.07), the UXA-90's likely
 * ankle servo: a command is 0xFF, then (mode << 5) | id, data bytes, and a checksum that
 * XORs the bytes after the header and keeps 7 bits; the servo answers with two bytes, its
 * load and its position (0-254). Pure functions: the board file sends and receives. */
#ifndef BALANCE_WCK_H
#define BALANCE_WCK_H

#include <stdbool.h>
#include <stdint.h>

#define WCK_HEADER 0xFFu
#define WCK_POSITION_COMMAND_BYTES 4u
#define WCK_REPLY_BYTES 2u
#define WCK_POSITION_MAX 254u
#define WCK_ID_MAX 30u
#define WCK_TORQUE_LEVEL_MAX 4u   /* the position command's mode field: 0 the strongest */

uint8_t wck_checksum(const uint8_t *data, uint32_t n);
/* The 4-byte position move command to `id` at `torque_level` (0-4), to `position` (0-254). */
void wck_position_command(uint8_t id, uint8_t torque_level, uint8_t position, uint8_t *out);
/* A reply is its load and position; false when it cannot be one (a position above 254). */
bool wck_reply(const uint8_t *reply, uint8_t *load, uint8_t *position);
/* The command count nearest to `angle` rad from the centre count at `resolution` rad a
 * count, inside 0-254. */
uint8_t wck_position_count(float angle, float resolution, uint8_t centre);

#endif
