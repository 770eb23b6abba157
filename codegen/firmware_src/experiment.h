/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* An identification experiment on the robot: the plan `balance experiment` makes and proves
 * in simulation (sim/ident/experiment.py), sent in the link's experiment frame. From the first
 * armed tick after the frame arrives, each command gets its maximal-length PRBS (the same
 * sequence the simulator adds), within the command's bound, for the plan's ticks. It stops
 * for good, and says so in the board status, when the measured tilt leaves +-theta_bound,
 * the cart leaves [y_low, y_high], or the supervisor disarms or cuts off. On a tick whose
 * controller status is a fault the commands get no excitation (the sequence goes on). */
#ifndef BALANCE_EXPERIMENT_H
#define BALANCE_EXPERIMENT_H

#include <stdbool.h>
#include <stdint.h>

#include "balance.h"
#include "balance_link.h"

/* Stage a plan (it replaces a running one at the next armed tick); false, and nothing
 * staged, for a plan the board cannot run (an unknown register length, a zero hold, an
 * amplitude outside [0, the command's bound], or bounds that are not finite). */
bool experiment_request(const balance_link_experiment_t *plan);
/* After the supervisor's step: this tick's excitation added to out->u_c and out->tau. */
void experiment_apply(const balance_input_t *in, balance_output_t *out);
/* BALANCE_BOARD_EXPERIMENT when the last tick's commands carry the excitation (a fault
 * tick's too: the sequence went on); BALANCE_BOARD_EXPERIMENT_STOPPED once
 * a plan was stopped before its end (until the next plan starts); and
 * BALANCE_BOARD_EXPERIMENT_REFUSED when the last plan sent was refused. */
uint32_t experiment_status(void);

#endif
