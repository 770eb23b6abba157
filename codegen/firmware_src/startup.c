/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design; compiled with the generated c/balance.c. */
/* Cortex-M start-up: vector table, FPU enable (where there is one), .data copy, .bss zero,
 * then main(). */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
extern int main(void);
void Reset_Handler(void);
void Default_Handler(void);
void HardFault_Handler(void);
void SysTick_Handler(void) __attribute__((weak, alias("Default_Handler")));
void NMI_Handler(void) __attribute__((weak, alias("Default_Handler")));
void MemManage_Handler(void) __attribute__((weak, alias("HardFault_Handler")));
void BusFault_Handler(void) __attribute__((weak, alias("HardFault_Handler")));
void UsageFault_Handler(void) __attribute__((weak, alias("HardFault_Handler")));
#ifdef BALANCE_SEMIHOSTING
extern void initialise_monitor_handles(void);
extern void exit(int status) __attribute__((noreturn));
#endif

#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)

__attribute__((section(".isr_vector"), used))
void (*const vector_table[16])(void) = {
    (void (*)(void))(&_estack), Reset_Handler, NMI_Handler, HardFault_Handler,
    MemManage_Handler, BusFault_Handler, UsageFault_Handler, 0, 0, 0, 0,
    Default_Handler, Default_Handler, 0, Default_Handler, SysTick_Handler,
};

void Reset_Handler(void)
{
#if defined(__ARM_FP)
    SCB_CPACR |= (0xFu << 20); /* CP10, CP11 full access: before any float instruction */
    __asm volatile("dsb\n\tisb" ::: "memory");
#endif
    uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (uint32_t *dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0u;
    }
#ifdef BALANCE_SEMIHOSTING
    initialise_monitor_handles();
    exit(main()); /* the semihosted run ends with main's status */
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
    register uint32_t reason __asm("r0") = 0x18u;      /* SYS_EXIT */
    register uint32_t code __asm("r1") = 0x20023u;     /* ADP_Stopped_RunTimeErrorUnknown */
    __asm volatile("bkpt 0xAB" : : "r"(reason), "r"(code) : "memory");
#endif
    for (;;) {
    }
}

void Default_Handler(void)
{
    HardFault_Handler();
}
