/* Firmware support shipped with the toolchain (codegen/firmware_src/), the same for every design; compiled with the generated c/balance.c. */
/* Processor-in-the-loop image (semihosting): reads float32 triples theta, y, y_dot from
 * pil_in.bin, runs balance_step on each, writes u_c, y_ref, v, status, tau to pil_out.bin. */
#include <stdint.h>
#include <stdio.h>

#include "balance.h"

int main(void)
{
    FILE *in = fopen("pil_in.bin", "rb");
    FILE *out = fopen("pil_out.bin", "wb");
    if (in == NULL || out == NULL) {
        return 2;
    }
    static balance_state_t state;
    balance_init(&state);
    float sample[3];
    uint32_t steps = 0u;
    while (fread(sample, sizeof(float), 3u, in) == 3u) {
        const balance_input_t x = {sample[0], sample[1], sample[2]};
        balance_output_t y;
        balance_step(&state, &x, &y);
        const float row[3] = {y.u_c, y.y_ref, y.v};
        fwrite(row, sizeof(float), 3u, out);
        fwrite(&y.status, sizeof(uint32_t), 1u, out);
        fwrite(&y.tau, sizeof(float), 1u, out);
        steps++;
    }
    fclose(in);
    fclose(out);
    return steps > 0u ? 0 : 3;
}
