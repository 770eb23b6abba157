/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* The simulation board file of `balance hil`: the same HAL as hal_board.c, with the robot
 * on the host. Each tick, the first sensor read blocks for one sensor frame {theta, y,
 * y_dot} (float32) from the host file hil_in; hal_report, the last call of the tick, answers
 * with the actuator frame {u_c, tau, status} (float32, float32, uint32) on hil_out. Both
 * are named pipes the host opened, reached through semihosting (SYS_OPEN, SYS_READ,
 * SYS_WRITE). When the host closes hil_in the run ends (SYS_EXIT, status 0). */
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "balance.h"
#include "hal.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#ifndef BALANCE_CORE_CLOCK_HZ
#define BALANCE_CORE_CLOCK_HZ 168000000u /* the SysTick clock of the emulated part */
#endif

#define SYS_OPEN 0x01u
#define SYS_WRITE 0x05u
#define SYS_READ 0x06u
#define SYS_EXIT 0x18u
#define OPEN_READ_BINARY 1u
#define OPEN_WRITE_BINARY 5u
#define ADP_STOPPED_APPLICATION_EXIT 0x20026u
#define ADP_STOPPED_RUN_TIME_ERROR 0x20023u

static int32_t semihost(uint32_t op, void *args)
{
    register uint32_t r0 __asm("r0") = op;
    register void *r1 __asm("r1") = args;
    __asm volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return (int32_t)r0;
}

static void stop(uint32_t reason)
{
    (void)semihost(SYS_EXIT, (void *)reason);
    for (;;) {
    }
}

static int32_t open_file(const char *name, uint32_t mode)
{
    uint32_t args[3] = {(uint32_t)name, mode, (uint32_t)strlen(name)};
    int32_t handle = semihost(SYS_OPEN, args);
    if (handle < 0) {
        stop(ADP_STOPPED_RUN_TIME_ERROR);
    }
    return handle;
}

static int32_t sensors_in;
static int32_t actuators_out;
static float frame_in[3];
static bool fresh;
static float u_c_out;
static float tau_out;

void hal_init(uint32_t control_hz)
{
    sensors_in = open_file("hil_in", OPEN_READ_BINARY);
    actuators_out = open_file("hil_out", OPEN_WRITE_BINARY);
    SYST_RVR = BALANCE_CORE_CLOCK_HZ / control_hz - 1u;
    SYST_CVR = 0u;
    SYST_CSR = 0x7u; /* processor clock, interrupt, enable */
}

/* SYS_READ returns the number of bytes it could not read: anything short is the end. */
static void read_frame(void)
{
    if (!fresh) {
        uint32_t args[3] = {(uint32_t)sensors_in, (uint32_t)frame_in, sizeof frame_in};
        if (semihost(SYS_READ, args) != 0) {
            stop(ADP_STOPPED_APPLICATION_EXIT);
        }
        fresh = true;
    }
}

float hal_imu_tilt_rad(void) { read_frame(); return frame_in[0]; }
float hal_cart_position_m(void) { read_frame(); return frame_in[1]; }
float hal_cart_velocity_m_s(void) { read_frame(); return frame_in[2]; }
void hal_motor_force_n(float u_c) { u_c_out = u_c; }
void hal_ankle_torque_nm(float tau) { tau_out = tau; }

void hal_report(uint32_t status)
{
    uint8_t frame[12];
    memcpy(&frame[0], &u_c_out, 4u);
    memcpy(&frame[4], &tau_out, 4u);
    memcpy(&frame[8], &status, 4u);
    uint32_t args[3] = {(uint32_t)actuators_out, (uint32_t)frame, sizeof frame};
    if (semihost(SYS_WRITE, args) != 0) {
        stop(ADP_STOPPED_RUN_TIME_ERROR);
    }
    fresh = false;
}
