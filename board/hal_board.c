/* The board file: YOURS TO EDIT. `balance firmware` copies this starting point to
 * board/hal_board.c where none exists and never overwrites it; `balance check` does not
 * look at it. Every function marked FILL IN must be written for the real actuator board
 * (IMU driver, encoder timer, motor PWM). As shipped, the sensors read the balance point
 * and the motor output is discarded, so the image links and runs unattended. */
#include "balance.h"
#include "hal.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define CORE_CLOCK_HZ 168000000u /* FILL IN: the board's HCLK after clock setup (STM32F405: 168 MHz) */

void hal_init(uint32_t control_hz)
{
    /* FILL IN: clock tree, IMU (I2C/SPI), encoder timer, motor PWM and driver enable. */
    SYST_RVR = CORE_CLOCK_HZ / control_hz - 1u;
    SYST_CVR = 0u;
    SYST_CSR = 0x7u; /* processor clock, interrupt, enable */
}

float hal_imu_tilt_rad(void) { return 0.0f; }                 /* FILL IN */
float hal_cart_position_m(void) { return BALANCE_Y_EQ_M; }    /* FILL IN */
float hal_cart_velocity_m_s(void) { return 0.0f; }            /* FILL IN */
void hal_motor_force_n(float u_c) { (void)u_c; }              /* FILL IN */
void hal_ankle_torque_nm(float tau) { (void)tau; }            /* FILL IN */
void hal_report(uint32_t status) { (void)status; }            /* FILL IN */
