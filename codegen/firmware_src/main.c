/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design; compiled with the generated c/balance.c. */
/* The control loop: SysTick at 1/Ts raises a tick; each tick reads the sensors, runs the
 * supervisor (arming, fall cut-off, sensor faults) around balance_step (Eq. 7-37,
 * generated), commands the actuators, kicks the watchdog and reports the status word. A
 * tick whose work runs into the next tick is an overrun: counted in the status word's top
 * byte and flagged for that tick. */
#include <stdbool.h>
#include <stdint.h>

#include "balance.h"
#include "hal.h"
#include "supervisor.h"

#define OVERRUNS_MAX 255u

static volatile uint32_t ticks;

void SysTick_Handler(void); /* the vector table's (startup.c) */

void SysTick_Handler(void)
{
    ticks++;
}

int main(void)
{
    static supervisor_t supervisor;
    uint32_t done = 0u;
    uint32_t overruns = 0u;
    supervisor_init(&supervisor);
    hal_init(BALANCE_CONTROL_HZ);
    for (;;) {
        while (ticks == done) {
            __asm volatile("wfi");
        }
        done = ticks;
        balance_input_t in = {0};
        bool fresh = hal_read_sensors(&in);
        balance_output_t out;
        supervisor_step(&supervisor, &in, fresh, &out);
        hal_motor_force_n(out.u_c);
        hal_ankle_torque_nm(out.tau);
        hal_watchdog_kick();
        uint32_t status = out.status;
        if (ticks != done) {
            status |= BALANCE_STATUS_OVERRUN;
            if (overruns < OVERRUNS_MAX) {
                overruns++;
            }
        }
        hal_report(status | (overruns << BALANCE_STATUS_OVERRUN_SHIFT));
    }
}
