/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design; compiled with the generated c/balance_imu.c. */
/* Processor-in-the-loop image of the board's tilt filter (semihosting): reads records of the
 * IMU's counts (accel_y, accel_z, gyro_x, reserved: int16 each) from pil_imu_in.bin, runs
 * balance_imu_step on each (the simulated IMU's mounting, sign 1) and writes each tilt and
 * rate (float32, float32) to pil_imu_out.bin. */
#include <stdint.h>
#include <stdio.h>

#include "balance_imu.h"

typedef struct {
    int16_t accel_y;
    int16_t accel_z;
    int16_t gyro_x;
    int16_t reserved;
} counts_t;

typedef struct {
    float theta;
    float theta_dot;
} tilt_t;

/* 0 after at least one step, 3 for an empty input. */
static int run(FILE *in, FILE *out)
{
    static balance_imu_t imu;
    balance_imu_init(&imu, 1.0f);
    counts_t x;
    uint32_t steps = 0u;
    while (fread(&x, sizeof x, 1u, in) == 1u) {
        tilt_t y;
        balance_imu_step(&imu, x.accel_y, x.accel_z, x.gyro_x, &y.theta, &y.theta_dot);
        (void)fwrite(&y, sizeof y, 1u, out);
        steps++;
    }
    return (steps > 0u) ? 0 : 3;
}

int main(void)
{
    FILE *in = fopen("pil_imu_in.bin", "rb");
    FILE *out = fopen("pil_imu_out.bin", "wb");
    int status = 2;
    if ((in != NULL) && (out != NULL)) {
        status = run(in, out);
    }
    if (in != NULL) {
        (void)fclose(in);
    }
    if (out != NULL) {
        (void)fclose(out);
    }
    return status;
}
