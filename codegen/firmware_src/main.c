/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design; compiled with the generated c/balance.c. */
/* The control loop: SysTick at 1/Ts raises a tick; each tick reads the sensors, runs
 * balance_step (Eq. 7-37, generated) and commands the motor. */
#include <stdint.h>

#include "balance.h"
#include "hal.h"

static volatile uint32_t ticks;

void SysTick_Handler(void)
{
    ticks++;
}

int main(void)
{
    static balance_state_t state;
    balance_init(&state);
    hal_init(BALANCE_CONTROL_HZ);
    uint32_t done = 0u;
    for (;;) {
        while (ticks == done) {
            __asm volatile("wfi");
        }
        done = ticks;
        balance_input_t in; /* one statement each: the sensors are read in this order */
        in.theta = hal_imu_tilt_rad();
        in.y = hal_cart_position_m();
        in.y_dot = hal_cart_velocity_m_s();
        balance_output_t out;
        balance_step(&state, &in, &out);
        hal_motor_force_n(out.u_c);
        hal_ankle_torque_nm(out.tau);
        hal_report(out.status);
    }
}
