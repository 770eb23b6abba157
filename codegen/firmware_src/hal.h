/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design; compiled with the generated c/balance.c. */
/* The board interface the control loop needs. hal_board.c implements it for the robot;
 * hal_sim.c for `balance hil`. Units and signs are those of balance_input_t (balance.h):
 * theta in rad, positive toward the cart's side; y in m from B along the rail; y_dot in
 * m/s; theta_dot in rad/s (the gyro) along +theta; u_c in N along +y; tau in N m about the
 * ankle along +theta. */
#ifndef BALANCE_HAL_H
#define BALANCE_HAL_H

#include <stdbool.h>
#include <stdint.h>

#include "balance.h"
#include "balance_link.h"

/* Clocks, IMU, encoder and motor drivers with both outputs off, SysTick at control_hz,
 * and the independent watchdog (timeout BALANCE_WATCHDOG_MS), in that order. */
void hal_init(uint32_t control_hz);
/* theta, y, y_dot and theta_dot of this tick, read in that order; false when a sensor gave no fresh
 * value this tick (the frame is lost: *in is not used). */
bool hal_read_sensors(balance_input_t *in);
void hal_motor_force_n(float u_c);      /* cart force command; 0 drives nothing */
void hal_ankle_torque_nm(float tau);    /* ankle servo torque command; 0 drives nothing */
void hal_watchdog_kick(void);           /* once per tick, after the commands */
/* From the tick interrupt while the main loop is stuck (main.c): both outputs to what drives
 * nothing, at once, without waiting on anything the main loop may hold. */
void hal_outputs_off(void);
void hal_report(uint32_t status);       /* the status word of the tick (LED, log, telemetry) */
/* The tick's telemetry frame, last: main.c fills in what the loop knows (tick, inputs,
 * outputs, status, adaptive gains, overruns); the board file adds its link and servo
 * counters and sends it; a board file without a link defines it empty. */
void hal_telemetry(balance_link_telemetry_t *t);
/* The build ID in the image's note section (build_id.c), BALANCE_BUILD_ID_BYTES long. */
const uint8_t *balance_build_id(void);

#endif
