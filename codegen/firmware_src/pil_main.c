/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design; compiled with the generated c/balance.c. */
/* Processor-in-the-loop image (semihosting): reads balance_input_t records (theta, y,
 * y_dot, theta_dot) from pil_in.bin, runs balance_step on each, writes each balance_output_t to pil_out.bin. */
#include <stdint.h>
#include <stdio.h>

#include "balance.h"

/* 0 after at least one step, 3 for an empty input. */
static int run(FILE *in, FILE *out)
{
    static balance_state_t state;
    balance_init(&state);
    balance_input_t x;
    uint32_t steps = 0u;
    while (fread(&x, sizeof x, 1u, in) == 1u) {
        balance_output_t y;
        balance_step(&state, &x, &y);
        (void)fwrite(&y, sizeof y, 1u, out); /* decoded field by field from derive/controller.py */
        steps++;
    }
    return (steps > 0u) ? 0 : 3;
}

int main(void)
{
    FILE *in = fopen("pil_in.bin", "rb");
    FILE *out = fopen("pil_out.bin", "wb");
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
