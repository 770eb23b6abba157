/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* The build ID (codegen/firmware.py build_id: one hash over the derivation program, the
 * parameter file, the printer, the templates, the generated C and the firmware sources) in
 * an ELF note, SHT_NOTE layout, kept at a fixed place in flash; the hello frame sends it. */
#include <stdint.h>

#include "hal.h"

#ifndef BALANCE_BUILD_ID_INIT
#error "BALANCE_BUILD_ID_INIT: codegen/firmware.py passes the build ID's bytes"
#endif

#define NOTE_TYPE_BUILD_ID 0x42494431u /* "BID1" */

typedef struct {
    uint32_t namesz;
    uint32_t descsz;
    uint32_t type;
    char name[8];
    uint8_t desc[BALANCE_BUILD_ID_BYTES];
} build_id_note_t;

__attribute__((section(".note.balance.build_id"), used, aligned(4)))
static const build_id_note_t build_id_note = {
    8u, BALANCE_BUILD_ID_BYTES, NOTE_TYPE_BUILD_ID, "BALANCE", {BALANCE_BUILD_ID_INIT}};

const uint8_t *balance_build_id(void)
{
    return build_id_note.desc;
}
