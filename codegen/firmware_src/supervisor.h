/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design; compiled with the generated c/balance.c. */
/* The supervisor between the HAL and balance_step: arming, the fall cut-off and the
 * sensor-fault latches of derive/safety.py, through balance.h's BALANCE_FALL_*,
 * BALANCE_ARM_* and supervisor status bits. The caller owns the state. */
#ifndef BALANCE_SUPERVISOR_H
#define BALANCE_SUPERVISOR_H

#include <stdbool.h>
#include <stdint.h>

#include "balance.h"

typedef struct {
    balance_state_t controller;
    float last_theta;      /* the last valid sample's tilt and cart position */
    float last_y;
    uint32_t valid_run;    /* disarmed: valid samples in a row inside the arming window */
    uint32_t invalid_run;  /* armed: invalid or lost samples in a row */
    uint32_t still_run;    /* armed: samples in a row with the tilt bit-identical */
    uint32_t tip_run;      /* armed: samples in a row with |tau| at the tipping limit */
    uint32_t latched;      /* the cut-off's causes; 0 while none */
    bool armed;
} supervisor_t;

void supervisor_init(supervisor_t *s);
/* One tick: the commands to apply and the status word in *out (u_c = tau = 0 unless armed
 * and not cut off). `fresh` is hal_read_sensors' result. */
void supervisor_step(supervisor_t *s, const balance_input_t *in, bool fresh, balance_output_t *out);

#endif
