/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design; compiled with the generated c/balance.c. */
/* The board interface the control loop needs. hal_board.c implements it. */
#ifndef BALANCE_HAL_H
#define BALANCE_HAL_H

#include <stdint.h>

void hal_init(uint32_t control_hz);     /* clocks, IMU, encoder, motor driver, SysTick at control_hz */
float hal_imu_tilt_rad(void);           /* theta: stance-leg tilt from vertical */
float hal_cart_position_m(void);        /* y: cart position along the rail */
float hal_cart_velocity_m_s(void);      /* y_dot */
void hal_motor_force_n(float u_c);      /* cart force command */
void hal_ankle_torque_nm(float tau);    /* ankle servo torque command (0 without an ankle loop) */
void hal_report(uint32_t status);       /* status bits of balance_step (LED, log) */

#endif
