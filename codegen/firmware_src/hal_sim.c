/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design. */
/* The simulation board file of `balance hil`: the same HAL as hal_board.c, with the robot
 * on the host. Each tick, hal_read_sensors blocks for one sensor frame {theta, y, y_dot,
 * theta_dot, flags, accel_y, accel_z, gyro_x, reserved} (float32 x 4, uint32, int16 x 4) from
 * the host file hil_in; with FRAME_IMU the tilt and its rate are the generated complementary
 * filter's (balance_imu_step) on the frame's IMU counts, as the board file's are on its
 * MPU-6000's. hal_report, the last call of the tick, answers with the actuator frame {u_c,
 * tau, status, theta, theta_dot} (float32 x 2, uint32, float32 x 2: what the controller read)
 * on hil_out. Both are named pipes the host opened, reached through semihosting (SYS_OPEN,
 * SYS_READ, SYS_WRITE). When the host closes hil_in the run ends (SYS_EXIT, status 0).
 * The host injects faults through the flags (sim/board/hil.py): FRAME_LOST makes the read fail,
 * FRAME_LATE holds it until SysTick has wrapped (the tick overruns). A tick that reports
 * without having kicked the watchdog ends the run with an error. */
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "balance.h"
#include "balance_imu.h"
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

static int32_t semihost(uint32_t op, uint32_t args)
{
    register uint32_t r0 __asm("r0") = op;
    register uint32_t r1 __asm("r1") = args;
    __asm volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return (int32_t)r0;
}

static void stop(uint32_t reason)
{
    (void)semihost(SYS_EXIT, reason);
    for (;;) {
    }
}

static int32_t open_file(const char *name, uint32_t mode)
{
    uint32_t args[3] = {(uint32_t)name, mode, (uint32_t)strlen(name)};
    int32_t handle = semihost(SYS_OPEN, (uint32_t)args);
    if (handle < 0) {
        stop(ADP_STOPPED_RUN_TIME_ERROR);
    }
    return handle;
}

#define FRAME_LOST 0x1u
#define FRAME_LATE 0x2u
#define FRAME_IMU 0x4u
#define SYST_COUNTFLAG 0x10000u

static int32_t sensors_in;
static int32_t actuators_out;
typedef struct {
    float theta;
    float y;
    float y_dot;
    float theta_dot;
    uint32_t flags;
    int16_t accel_y;
    int16_t accel_z;
    int16_t gyro_x;
    int16_t reserved;
} sensor_frame_t;
typedef struct {
    float u_c;
    float tau;
    uint32_t status;
    float theta;
    float theta_dot;
} actuator_frame_t;

static sensor_frame_t frame_in;
static actuator_frame_t frame_out;
static bool kicked;
static balance_imu_t imu_filter;

void hal_init(uint32_t control_hz)
{
    sensors_in = open_file("hil_in", OPEN_READ_BINARY);
    actuators_out = open_file("hil_out", OPEN_WRITE_BINARY);
    balance_imu_init(&imu_filter, 1.0f); /* the simulated IMU's mounting */
    SYST_RVR = BALANCE_CORE_CLOCK_HZ / control_hz - 1u;
    SYST_CVR = 0u;
    SYST_CSR = 0x7u; /* processor clock, interrupt, enable */
}

/* SYS_READ returns the number of bytes it could not read: anything short is the end. */
static uint32_t read_frame(void)
{
    uint32_t args[3] = {(uint32_t)sensors_in, (uint32_t)&frame_in, sizeof frame_in};
    if (semihost(SYS_READ, (uint32_t)args) != 0) {
        stop(ADP_STOPPED_APPLICATION_EXIT);
    }
    return frame_in.flags;
}

static void wait_for_systick_wrap(void)
{
    (void)SYST_CSR; /* reading clears COUNTFLAG */
    while ((SYST_CSR & SYST_COUNTFLAG) == 0u) {
    }
}

bool hal_read_sensors(balance_input_t *in)
{
    uint32_t flags = read_frame();
    if ((flags & FRAME_LATE) != 0u) {
        wait_for_systick_wrap();
    }
    bool fresh = (flags & FRAME_LOST) == 0u;
    in->theta = frame_in.theta;
    in->theta_dot = frame_in.theta_dot;
    if (((flags & FRAME_IMU) != 0u) && fresh) {
        float theta = 0.0f;
        float rate = 0.0f;
        balance_imu_step(&imu_filter, frame_in.accel_y, frame_in.accel_z, frame_in.gyro_x, &theta,
                         &rate);
        in->theta = theta;
        in->theta_dot = rate;
    }
    in->y = frame_in.y;
    in->y_dot = frame_in.y_dot;
    frame_out.theta = in->theta;
    frame_out.theta_dot = in->theta_dot;
    return fresh;
}

void hal_motor_force_n(float u_c) { frame_out.u_c = u_c; }
void hal_ankle_torque_nm(float tau) { frame_out.tau = tau; }
void hal_watchdog_kick(void) { kicked = true; }
void hal_outputs_off(void)
{
    frame_out.u_c = 0.0f;
    frame_out.tau = 0.0f;
}

void hal_report(uint32_t status)
{
    if (!kicked) {
        stop(ADP_STOPPED_RUN_TIME_ERROR);
    }
    kicked = false;
    frame_out.status = status;
    uint32_t args[3] = {(uint32_t)actuators_out, (uint32_t)&frame_out, sizeof frame_out};
    if (semihost(SYS_WRITE, (uint32_t)args) != 0) {
        stop(ADP_STOPPED_RUN_TIME_ERROR);
    }
}

/* The semihosting link carries the actuator frame only: no telemetry. */
void hal_telemetry(balance_link_telemetry_t *t)
{
    (void)t;
}
