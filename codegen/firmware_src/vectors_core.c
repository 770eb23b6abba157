/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* The 16 Cortex-M exceptions alone: the vector table of a target without a part's own
 * (boards/<part>/vectors.c has the device interrupts too). */
#include <stdint.h>

#include "vectors.h"


__attribute__((section(".isr_vector"), used))
static void (*const vector_table[16])(void) = {
    (void (*)(void))(&_estack), Reset_Handler, NMI_Handler, HardFault_Handler,
    MemManage_Handler, BusFault_Handler, UsageFault_Handler, 0, 0, 0, 0,
    Default_Handler, Default_Handler, 0, Default_Handler, SysTick_Handler,
};
