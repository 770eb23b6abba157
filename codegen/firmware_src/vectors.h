/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* The core exception handlers the vector tables name (startup.c defines them, weakly where
 * a board may define its own). */
#ifndef BALANCE_VECTORS_H
#define BALANCE_VECTORS_H

#include <stdint.h>

extern uint32_t _estack;
void Reset_Handler(void);
void Default_Handler(void);
void HardFault_Handler(void);
void NMI_Handler(void);
void MemManage_Handler(void);
void BusFault_Handler(void);
void UsageFault_Handler(void);
void SysTick_Handler(void);

#endif
