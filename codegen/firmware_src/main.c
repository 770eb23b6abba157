/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design; compiled with the generated c/balance.c. */
/* The control loop: SysTick at 1/Ts raises a tick; each tick reads the sensors, runs the
 * supervisor (arming, fall cut-off, sensor faults) around balance_step (Eq. 7-37,
 * generated), commands the actuators, kicks the watchdog and reports the status word. The
 * tick interrupt is the deadman: while the main loop is more than BALANCE_DEADMAN_SAMPLES
 * ticks behind (stuck: a tick missed beyond one overrun), it turns both outputs off at every
 * tick (hal_outputs_off) until the loop commands again or the IWDG resets the part. A
 * tick whose work runs into the next tick is an overrun: counted in the status word's top
 * byte and flagged for that tick. Last, the tick's telemetry frame goes to the board file.
 * A parameter table the link staged (params.c) is swapped in at the start of a tick; an
 * experiment plan the link sent (experiment.c) adds its excitation to the commands. */
#include <stdbool.h>
#include <stdint.h>

#include "balance.h"
#include "experiment.h"
#include "hal.h"
#include "params.h"
#include "supervisor.h"

#define OVERRUNS_MAX 255u

static volatile uint32_t ticks;
static volatile uint32_t commanded; /* the last tick whose commands the main loop wrote */

void SysTick_Handler(void); /* the vector table's (startup.c) */

void SysTick_Handler(void)
{
    ticks++;
    if ((ticks - commanded) > BALANCE_DEADMAN_SAMPLES) {
        hal_outputs_off();
    }
}

static void telemetry(uint32_t tick, const balance_input_t *in, const balance_output_t *out,
                      const balance_state_t *state, uint32_t status, uint32_t overruns)
{
    balance_link_telemetry_t t = {0};
    t.tick = tick;
    t.theta = in->theta;
    t.y = in->y;
    t.y_dot = in->y_dot;
    t.theta_dot = in->theta_dot;
    t.u_c = out->u_c;
    t.y_ref = out->y_ref;
    t.v = out->v;
    t.status = status;
    t.tau = out->tau;
    t.k_x1 = state->k_x1;
    t.k_x2 = state->k_x2;
    t.k_r = state->k_r;
    t.overruns = overruns;
    t.params_crc = params_table_crc(&state->params);
    t.params_refused = params_refusals();
    hal_telemetry(&t);
}

int main(void)
{
    static supervisor_t supervisor;
    uint32_t done = 0u;
    uint32_t overruns = 0u;
    uint32_t overruns_total = 0u;
    supervisor_init(&supervisor);
    params_attach(&supervisor.controller.params);
    hal_init(BALANCE_CONTROL_HZ);
    for (;;) {
        while (ticks == done) {
            __asm volatile("wfi");
        }
        done = ticks;
        (void)params_commit(&supervisor.controller.params); /* a staged table, at the boundary */
        balance_input_t in = {0};
        bool fresh = hal_read_sensors(&in);
        balance_output_t out;
        supervisor_step(&supervisor, &in, fresh, &out);
        experiment_apply(&in, &out);
        hal_motor_force_n(out.u_c);
        hal_ankle_torque_nm(out.tau);
        commanded = done;
        hal_watchdog_kick();
        uint32_t status = out.status;
        if (ticks != done) {
            status |= BALANCE_STATUS_OVERRUN;
            if (overruns < OVERRUNS_MAX) {
                overruns++;
            }
            overruns_total++;
        }
        status |= overruns << BALANCE_STATUS_OVERRUN_SHIFT;
        hal_report(status);
        telemetry(done, &in, &out, &supervisor.controller, status, overruns_total);
    }
}
