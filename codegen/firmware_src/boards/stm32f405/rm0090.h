/* Firmware support shipped with the toolchain (codegen/firmware_src/boards/stm32f405/). */
/* The STM32F405 registers the board file uses, named after the reference manual RM0090
 * (rev 19) and the Cortex-M4 generic user guide; only these, in one place. Debian ships no
 * CMSIS device header for the STM32F4 (and none on PyPI fits), so they are written here. */
#ifndef BALANCE_RM0090_H
#define BALANCE_RM0090_H

#include <stdint.h>

#define REG32(address) (*(volatile uint32_t *)(address))

/* RCC (RM0090 7.3) */
#define RCC_BASE 0x40023800u
#define RCC_CR REG32(RCC_BASE + 0x00u)
#define RCC_PLLCFGR REG32(RCC_BASE + 0x04u)
#define RCC_CFGR REG32(RCC_BASE + 0x08u)
#define RCC_AHB1ENR REG32(RCC_BASE + 0x30u)
#define RCC_APB1ENR REG32(RCC_BASE + 0x40u)
#define RCC_APB2ENR REG32(RCC_BASE + 0x44u)
#define RCC_CSR REG32(RCC_BASE + 0x74u)
#define RCC_CR_HSION 0x00000001u
#define RCC_CR_HSEON 0x00010000u
#define RCC_CR_HSERDY 0x00020000u
#define RCC_CR_PLLON 0x01000000u
#define RCC_CR_PLLRDY 0x02000000u
#define RCC_PLLCFGR_PLLSRC_HSE 0x00400000u
#define RCC_CFGR_SW_PLL 0x2u
#define RCC_CFGR_SW_MASK 0x3u
#define RCC_CFGR_SWS_PLL 0x00000008u
#define RCC_CFGR_SWS_MASK 0x0000000Cu
#define RCC_CFGR_PPRE1_DIV4 0x00001400u
#define RCC_CFGR_PPRE2_DIV2 0x00008000u
#define RCC_AHB1ENR_GPIOAEN 0x00000001u
#define RCC_AHB1ENR_GPIOBEN 0x00000002u
#define RCC_APB1ENR_TIM2EN 0x00000001u
#define RCC_APB1ENR_TIM3EN 0x00000002u
#define RCC_APB1ENR_USART2EN 0x00020000u
#define RCC_APB1ENR_PWREN 0x10000000u
#define RCC_APB2ENR_USART1EN 0x00000010u
#define RCC_APB2ENR_SPI1EN 0x00001000u
#define RCC_CSR_RMVF 0x01000000u                 /* write 1: clear the reset flags */
#define RCC_CSR_IWDGRSTF 0x20000000u             /* the last reset was the IWDG's */

/* Flash interface (RM0090 3.9) and power controller (5.4) */
#define FLASH_ACR REG32(0x40023C00u)
#define FLASH_ACR_LATENCY_5WS 0x5u
#define FLASH_ACR_PRFTEN 0x00000100u
#define FLASH_ACR_ICEN 0x00000200u
#define FLASH_ACR_DCEN 0x00000400u
#define PWR_CR REG32(0x40007000u)
#define PWR_CR_VOS 0x00004000u

/* GPIO (RM0090 8.4) */
#define GPIOA_BASE 0x40020000u
#define GPIOB_BASE 0x40020400u
#define GPIO_MODER(base) REG32((base) + 0x00u)
#define GPIO_OSPEEDR(base) REG32((base) + 0x08u)
#define GPIO_PUPDR(base) REG32((base) + 0x0Cu)
#define GPIO_BSRR(base) REG32((base) + 0x18u)
#define GPIO_AFRL(base) REG32((base) + 0x20u)
#define GPIO_AFRH(base) REG32((base) + 0x24u)
#define GPIO_MODE_OUTPUT 0x1u
#define GPIO_MODE_AF 0x2u

/* USART (RM0090 30.6) */
#define USART1_BASE 0x40011000u
#define USART2_BASE 0x40004400u
#define USART_SR(base) REG32((base) + 0x00u)
#define USART_DR(base) REG32((base) + 0x04u)
#define USART_BRR(base) REG32((base) + 0x08u)
#define USART_CR1(base) REG32((base) + 0x0Cu)
#define USART_SR_ORE 0x00000008u
#define USART_SR_RXNE 0x00000020u
#define USART_SR_TXE 0x00000080u
#define USART_CR1_RE 0x00000004u
#define USART_CR1_TE 0x00000008u
#define USART_CR1_RXNEIE 0x00000020u
#define USART_CR1_TXEIE 0x00000080u
#define USART_CR1_UE 0x00002000u

/* General-purpose timers TIM2 to TIM5 (RM0090 18.4) */
#define TIM2_BASE 0x40000000u
#define TIM3_BASE 0x40000400u
#define TIM_CR1(base) REG32((base) + 0x00u)
#define TIM_SMCR(base) REG32((base) + 0x08u)
#define TIM_EGR(base) REG32((base) + 0x14u)
#define TIM_CCMR1(base) REG32((base) + 0x18u)
#define TIM_CCER(base) REG32((base) + 0x20u)
#define TIM_CNT(base) REG32((base) + 0x24u)
#define TIM_PSC(base) REG32((base) + 0x28u)
#define TIM_ARR(base) REG32((base) + 0x2Cu)
#define TIM_CCR1(base) REG32((base) + 0x34u)
#define TIM_CR1_CEN 0x00000001u
#define TIM_CR1_ARPE 0x00000080u
#define TIM_EGR_UG 0x00000001u
#define TIM_SMCR_SMS_ENCODER3 0x3u          /* counts on both edges of TI1 and TI2 */
#define TIM_CCMR1_CC1S_TI1 0x00000001u
#define TIM_CCMR1_CC2S_TI2 0x00000100u
#define TIM_CCMR1_OC1M_PWM1 0x00000060u
#define TIM_CCMR1_OC1PE 0x00000008u
#define TIM_CCER_CC1E 0x00000001u

/* SPI (RM0090 28.5) */
#define SPI1_BASE 0x40013000u
#define SPI_CR1(base) REG32((base) + 0x00u)
#define SPI_SR(base) REG32((base) + 0x08u)
#define SPI_DR(base) REG32((base) + 0x0Cu)
#define SPI_CR1_CPHA 0x00000001u
#define SPI_CR1_CPOL 0x00000002u
#define SPI_CR1_MSTR 0x00000004u
#define SPI_CR1_BR_DIV128 0x00000030u
#define SPI_CR1_SPE 0x00000040u
#define SPI_CR1_SSI 0x00000100u
#define SPI_CR1_SSM 0x00000200u
#define SPI_SR_RXNE 0x00000001u
#define SPI_SR_TXE 0x00000002u

/* Independent watchdog (RM0090 21.4), clocked by the ~32 kHz LSI */
#define IWDG_KR REG32(0x40003000u)
#define IWDG_PR REG32(0x40003004u)
#define IWDG_RLR REG32(0x40003008u)
#define IWDG_KR_START 0xCCCCu
#define IWDG_KR_UNLOCK 0x5555u
#define IWDG_KR_RELOAD 0xAAAAu

/* Cortex-M4 core: SysTick and the NVIC */
#define SYST_CSR REG32(0xE000E010u)
#define SYST_RVR REG32(0xE000E014u)
#define SYST_CVR REG32(0xE000E018u)
#define SYST_CSR_ENABLE_TICKINT_CORE 0x7u
#define SYST_CSR_ENABLE 0x1u
#define SYST_CSR_COUNTFLAG 0x00010000u
#define NVIC_ISER(n) REG32(0xE000E100u + (4u * (n)))
#define NVIC_ISPR(n) REG32(0xE000E200u + (4u * (n)))
#define NVIC_IPR_BYTE(irq) (*(volatile uint8_t *)(0xE000E400u + (irq)))
#define SCB_AIRCR REG32(0xE000ED0Cu)
#define SCB_AIRCR_SYSRESETREQ 0x05FA0004u          /* VECTKEY and SYSRESETREQ */

/* Device interrupt numbers (RM0090 table 61) */
#define USART1_IRQN 37u
#define USART2_IRQN 38u
#define STM32F405_IRQS 82u

#endif
