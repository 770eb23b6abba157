/* Sanitizer fuzz harness for the generated controller: reads float32 balance_input_t
 * records (theta, y, y_dot, theta_dot) from stdin, runs balance_step on each and aborts on any broken
 * invariant. Built with -fsanitize=address,undefined by tests/codegen/fuzz.py. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "balance.h"

#define INVALID_INPUT (BALANCE_STATUS_INPUT_NONFINITE | BALANCE_STATUS_INPUT_RANGE)

static void fail(unsigned long step, const char *what, const balance_input_t *in,
                 const balance_output_t *out)
{
    fprintf(stderr, "step %lu: %s (in %g %g %g %g -> u_c %g y_ref %g v %g tau %g status 0x%x)\n",
            step, what, (double)in->theta, (double)in->y, (double)in->y_dot, (double)in->theta_dot,
            (double)out->u_c,
            (double)out->y_ref, (double)out->v, (double)out->tau, (unsigned)out->status);
    abort();
}

int main(void)
{
    balance_state_t s;
    balance_init(&s);
    float row[4];
    unsigned long step = 0ul;
    while (fread(row, sizeof(float), 4u, stdin) == 4u) {
        const balance_input_t in = {row[0], row[1], row[2], row[3]};
        balance_output_t out;
        balance_state_t before;
        memcpy(&before, &s, sizeof s);
        balance_step(&s, &in, &out);
        if (!(isfinite(out.u_c) && isfinite(out.y_ref) && isfinite(out.v) && isfinite(out.tau)))
            fail(step, "non-finite output", &in, &out);
        if (fabsf(out.u_c) > BALANCE_F_MAX_N) fail(step, "|u_c| > F_max", &in, &out);
        if (out.y_ref < BALANCE_Y_MIN_M || out.y_ref > BALANCE_Y_MAX_M)
            fail(step, "y_ref outside the travel", &in, &out);
        if (fabsf(out.tau) > BALANCE_TAU_MAX_NM) fail(step, "|tau| beyond the sole", &in, &out);
        const int valid = isfinite(in.theta) && isfinite(in.y) && isfinite(in.y_dot)
                          && isfinite(in.theta_dot);
        if (!valid && !(out.status & BALANCE_STATUS_INPUT_NONFINITE))
            fail(step, "NaN/Inf input without its status bit", &in, &out);
        if (out.status & INVALID_INPUT) {
            if (out.u_c != 0.0f) fail(step, "invalid input but u_c != 0", &in, &out);
            before.started = 0.0f; /* an input fault restarts the observer, nothing else */
            if (memcmp(&before, &s, sizeof s) != 0) fail(step, "invalid input changed the state", &in, &out);
        }
        step++;
    }
    printf("%lu steps\n", step);
    return 0;
}
