/* The board file: YOURS TO EDIT. `balance firmware --init-board FILE` writes this starting
 * point and nothing ever writes over it; `balance flash` refuses it while any FILL IN
 * mark is left. What a filled-in board file must do (docs/guide.md, "The pre-flash gate,
 * the board file and the supervisor"):
 * - hal_init: clock tree first (CORE_CLOCK_HZ must be the resulting HCLK), then the IMU,
 *   the encoder timer and the motor drivers with both outputs off, then SysTick at
 *   control_hz, then the watchdog (below, written for the STM32F4's IWDG).
 * - hal_read_sensors: theta in rad, positive when the stance leg leans toward the cart's
 *   side; y in m, the cart's distance from B along the rail (0 at B, growing toward the
 *   cart's end); y_dot in m/s; theta_dot in rad/s, the gyro's rate along +theta. Return
 *   false when a sensor gave no fresh value this tick.
 * - hal_motor_force_n: N along +y (toward the cart's end); hal_ankle_torque_nm: N m about
 *   the ankle along +theta. 0 must mean no force and no torque.
 * As shipped, the sensors read the balance point and the commands are discarded, so the
 * image links and runs unattended and drives nothing. */
#include "balance.h"
#include "hal.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define CORE_CLOCK_HZ 168000000u /* FILL IN: the board's HCLK after clock setup (STM32F405: 168 MHz) */

/* STM32F4 independent watchdog (RM0090 section 21), clocked by the ~32 kHz LSI. */
#define IWDG_KR (*(volatile uint32_t *)0x40003000u)
#define IWDG_PR (*(volatile uint32_t *)0x40003004u)
#define IWDG_RLR (*(volatile uint32_t *)0x40003008u)
#define IWDG_SR (*(volatile uint32_t *)0x4000300Cu)
#define IWDG_START 0xCCCCu
#define IWDG_UNLOCK 0x5555u
#define IWDG_RELOAD 0xAAAAu
#define LSI_HZ 32000u /* nominal; 17-47 kHz over parts and temperature: the timeout scales */
#define IWDG_DIVIDER 4u /* PR = 0 */

static void watchdog_start(void)
{
    IWDG_KR = IWDG_START;
    IWDG_KR = IWDG_UNLOCK;
    IWDG_PR = 0u;
    IWDG_RLR = ((LSI_HZ / IWDG_DIVIDER) * BALANCE_WATCHDOG_MS) / 1000u;
    while (IWDG_SR != 0u) {
    }
    IWDG_KR = IWDG_RELOAD;
}

void hal_init(uint32_t control_hz)
{
    /* FILL IN: clock tree, IMU (I2C/SPI), encoder timer, motor PWM with the drivers off. */
    SYST_RVR = (CORE_CLOCK_HZ / control_hz) - 1u;
    SYST_CVR = 0u;
    SYST_CSR = 0x7u; /* processor clock, interrupt, enable */
    watchdog_start();
}

bool hal_read_sensors(balance_input_t *in)
{
    in->theta = 0.0f;           /* FILL IN: the IMU's fused tilt */
    in->y = BALANCE_Y_EQ_M;     /* FILL IN: the encoder count times m per count, from B */
    in->y_dot = 0.0f;           /* FILL IN: the encoder timer's speed, or the difference */
    in->theta_dot = 0.0f;       /* FILL IN: the gyro's rate about the tilt axis, rad/s */
    return true;
}

void hal_motor_force_n(float u_c) { (void)u_c; }              /* FILL IN */
void hal_ankle_torque_nm(float tau) { (void)tau; }            /* FILL IN */
void hal_watchdog_kick(void) { IWDG_KR = IWDG_RELOAD; }
void hal_outputs_off(void) {}                                 /* FILL IN: PWM duty 0, servo held */
void hal_report(uint32_t status) { (void)status; }            /* FILL IN */
void hal_telemetry(balance_link_telemetry_t *t) { (void)t; } /* FILL IN: the link, or none */
