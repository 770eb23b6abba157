/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design; compiled with the generated c/balance.c. */
/* Cortex-M start-up: FPU enable (where there is one), .data copy, .bss zero, then main().
 * The vector table is the part's (boards/<part>/vectors.c) or the core's (vectors_core.c). */
#include <stdint.h>

#include "vectors.h"

extern uint32_t _sidata;
extern uint32_t _sdata;
extern uint32_t _edata;
extern uint32_t _sbss;
extern uint32_t _ebss;
extern int main(void);
void SysTick_Handler(void) __attribute__((weak, alias("Default_Handler")));
void NMI_Handler(void) __attribute__((weak, alias("Default_Handler")));
void MemManage_Handler(void) __attribute__((weak, alias("HardFault_Handler")));
void BusFault_Handler(void) __attribute__((weak, alias("HardFault_Handler")));
void UsageFault_Handler(void) __attribute__((weak, alias("HardFault_Handler")));
#ifdef BALANCE_SEMIHOSTING
extern void initialise_monitor_handles(void);
#endif
#define SYS_EXIT 0x18u
#define ADP_STOPPED_APPLICATION_EXIT 0x20026u
#define ADP_STOPPED_RUN_TIME_ERROR 0x20023u

#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)

#ifdef BALANCE_SEMIHOSTING
/* SYS_EXIT: the semihosted run ends (QEMU's status 0 for an application exit, else 1). */
static void semihost_exit(uint32_t code)
{
    register uint32_t reason __asm("r0") = SYS_EXIT;
    register uint32_t value __asm("r1") = code;
    __asm volatile("bkpt 0xAB" : : "r"(reason), "r"(value) : "memory");
}
#endif

void Reset_Handler(void)
{
#if defined(__ARM_FP)
    SCB_CPACR |= (0xFu << 20); /* CP10, CP11 full access: before any float instruction */
    __asm volatile("dsb\n\tisb" ::: "memory");
#endif
    /* The linker's section bounds, compared as addresses (they are not one C object). */
    const uint32_t *src = &_sidata;
    uint32_t *dst = &_sdata;
    while ((uintptr_t)dst < (uintptr_t)&_edata) {
        *dst = *src;
        dst++;
        src++;
    }
    dst = &_sbss;
    while ((uintptr_t)dst < (uintptr_t)&_ebss) {
        *dst = 0u;
        dst++;
    }
#ifdef BALANCE_SEMIHOSTING
    initialise_monitor_handles();
    semihost_exit((main() == 0) ? ADP_STOPPED_APPLICATION_EXIT : ADP_STOPPED_RUN_TIME_ERROR);
#else
    (void)main();
#endif
    for (;;) {
    }
}

/* A fault ends a semihosted run with a non-zero status instead of hanging the test. */
void HardFault_Handler(void)
{
#ifdef BALANCE_SEMIHOSTING
    semihost_exit(ADP_STOPPED_RUN_TIME_ERROR);
#endif
    for (;;) {
    }
}

void Default_Handler(void)
{
    HardFault_Handler();
}
