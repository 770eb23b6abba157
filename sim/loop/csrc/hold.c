/* The simulator's hold step, compiled: one controller sample of a derived plant through
 * its hardware, for n runs (sim/loop/hold.py loads it). It is sim/loop/simulate.py hold_step written
 * in C, operation for operation in numpy's order, and is proven against it
 * (tests/sim/loop/test_hold.py): the same bits, except where numpy's tanh (the cart's Coulomb
 * friction) and the C library's differ in the last place.
 *
 * z (n x HOLD_STATES): theta, theta_dot, y, y_dot, applied force, applied torque, the
 * IMU's lagged tilt and rate. Host code in double; not for the board.
 *
 * The runs are independent: hold_path and hold_warm_up, whose calls each integrate many
 * samples, share them among `threads` POSIX threads (sim/loop/hold.py threads), started and
 * joined within the call, so nothing outlives it to trouble a fork. A run's operations are
 * the same on any thread, and so are its bits. hold_step, one sample, stays on the calling
 * thread: starting threads for so little work cost more than they gained. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <pthread.h>
#include <stddef.h>

enum { Z_THETA, Z_THETA_DOT, Z_Y, Z_Y_DOT, Z_FORCE, Z_TORQUE, Z_IMU, Z_IMU_RATE, HOLD_STATES };
enum { T_M11, T_M12, T_M21, T_M22, T_F1, T_F2, HOLD_TERMS };
enum { MAX_THREADS = 64, PARALLEL_RUNS = 64 };  /* fewer runs stay on the calling thread */

typedef void (*plant_dynamics_t)(const double robot[], const double c[], double theta,
                                 double theta_dot, double y, double y_dot, double u_c,
                                 double tau, double out[]);

/* One robot and its hardware per run (sim/loop/hold.py HoldModel: the same fields, in order). */
typedef struct {
    plant_dynamics_t dynamics;  /* generated/program/plant_<model>.c */
    size_t robot_inputs;        /* robot[] per run */
    size_t constants;           /* c[] per run (plant_<model>_constants) */
    const double *robot;
    const double *c;
    const double *cart_lag;     /* s; 0: the command is applied at the sample */
    const double *ankle_lag;    /* s */
    const double *ankle_rate_max;  /* N m/s */
    const double *theta_lag;    /* s, the IMU filter */
    const double *cart_coulomb; /* N */
    int servo;                  /* nonzero: the ankle command is a servo position */
    const double *servo_stiffness;    /* N m/rad, per run */
    const double *servo_damping;      /* N m s/rad */
    const double *servo_stall_torque; /* N m */
    const double *servo_no_load_speed; /* rad/s */
    double stiction_speed;      /* m/s, sim/loop/hardware.py CART_STICTION_SPEED */
    const unsigned *substeps;   /* RK4 steps per hold, per run (sim/loop/hardware.py substeps) */
    size_t threads;             /* the threads a call shares its runs among */
} hold_model_t;

/* What one run's rates need besides the state. */
typedef struct {
    const hold_model_t *m;
    size_t i;
    double u_cmd;
    double ankle_cmd;
    double push;
    double disturbance;
} hold_run_t;

/* numpy's maximum and minimum: NaN if either is NaN. */
static double np_maximum(double a, double b)
{
    return (isnan(a) || isnan(b)) ? (a + b) : ((a >= b) ? a : b);
}

static double np_minimum(double a, double b)
{
    return (isnan(a) || isnan(b)) ? (a + b) : ((a <= b) ? a : b);
}

static double np_clip(double x, double lo, double hi)
{
    return np_minimum(np_maximum(x, lo), hi);
}

/* sim/loop/hardware.py Lag.rate */
static double lag_rate(double command, double applied, double lag, double rate_max)
{
    const double rate = (lag > 0.0) ? ((command - applied) / lag) : 0.0;
    return np_minimum(np_maximum(rate, -rate_max), rate_max);
}

/* sim/loop/hardware.py direct */
static double direct(double command, double applied, double lag, double hold, double rate_max)
{
    const double step = np_clip(command - applied, -rate_max * hold, rate_max * hold);
    return (lag > 0.0) ? applied : (applied + step);
}

/* sim/loop/hardware.py Servo.torque */
static double servo_torque(const hold_model_t *m, size_t i, double q_cmd, double theta,
                           double theta_dot)
{
    const double available = m->servo_stall_torque[i]
        * np_clip(1.0 - (fabs(theta_dot) / m->servo_no_load_speed[i]), 0.0, 1.0);
    const double wanted = (m->servo_stiffness[i] * (q_cmd - theta))
        - (m->servo_damping[i] * theta_dot);
    return np_clip(wanted, -available, available);
}

/* sim/loop/simulate.py _with_hardware: d/dt of z for one run. */
static void rates(const hold_run_t *r, const double z[HOLD_STATES], double out[HOLD_STATES])
{
    const hold_model_t *m = r->m;
    const size_t i = r->i;
    const double coulomb = m->cart_coulomb[i] * tanh(z[Z_Y_DOT] / m->stiction_speed);
    const double force = (z[Z_FORCE] - coulomb) + r->disturbance;
    const double target = (m->servo != 0)
        ? servo_torque(m, i, r->ankle_cmd, z[Z_THETA], z[Z_THETA_DOT]) : r->ankle_cmd;
    double t[HOLD_TERMS];
    double det;

    m->dynamics(&m->robot[i * m->robot_inputs], &m->c[i * m->constants], z[Z_THETA],
                z[Z_THETA_DOT], z[Z_Y], z[Z_Y_DOT], force, z[Z_TORQUE] + r->push, t);
    det = (t[T_M11] * t[T_M22]) - (t[T_M12] * t[T_M21]);
    out[Z_THETA] = z[Z_THETA_DOT];
    out[Z_THETA_DOT] = ((t[T_M22] * t[T_F1]) - (t[T_M12] * t[T_F2])) / det;
    out[Z_Y] = z[Z_Y_DOT];
    out[Z_Y_DOT] = ((t[T_M11] * t[T_F2]) - (t[T_M21] * t[T_F1])) / det;
    out[Z_FORCE] = lag_rate(r->u_cmd, z[Z_FORCE], m->cart_lag[i], INFINITY);
    out[Z_TORQUE] = lag_rate(target, z[Z_TORQUE], m->ankle_lag[i], m->ankle_rate_max[i]);
    out[Z_IMU] = lag_rate(z[Z_THETA], z[Z_IMU], m->theta_lag[i], INFINITY);
    out[Z_IMU_RATE] = lag_rate(z[Z_THETA_DOT], z[Z_IMU_RATE], m->theta_lag[i], INFINITY);
}

/* sim/loop/plant.py rk4, in place. */
static void rk4(const hold_run_t *r, double x[HOLD_STATES], double dt)
{
    const double half = 0.5 * dt;
    const double sixth = dt / 6.0;
    double k1[HOLD_STATES];
    double k2[HOLD_STATES];
    double k3[HOLD_STATES];
    double k4[HOLD_STATES];
    double s[HOLD_STATES];
    size_t j;

    rates(r, x, k1);
    for (j = 0U; j < (size_t)HOLD_STATES; j++) {
        s[j] = x[j] + (half * k1[j]);
    }
    rates(r, s, k2);
    for (j = 0U; j < (size_t)HOLD_STATES; j++) {
        s[j] = x[j] + (half * k2[j]);
    }
    rates(r, s, k3);
    for (j = 0U; j < (size_t)HOLD_STATES; j++) {
        s[j] = x[j] + (dt * k3[j]);
    }
    rates(r, s, k4);
    for (j = 0U; j < (size_t)HOLD_STATES; j++) {
        x[j] = x[j] + (sixth * (((k1[j] + (2.0 * k2[j])) + (2.0 * k3[j])) + k4[j]));
    }
}

typedef void (*runs_t)(const void *args, size_t first, size_t last);

/* One thread's share of a call: runs [first, last). */
typedef struct {
    runs_t runs;
    const void *args;
    size_t first;
    size_t last;
} share_t;

static void *run_share(void *share)
{
    const share_t *s = (const share_t *)share;

    s->runs(s->args, s->first, s->last);
    return NULL;
}

/* runs over [0, n) in up to `threads` contiguous shares, the first on the calling thread; a
 * share whose thread cannot be started runs on the calling thread after its own. */
static void shared(runs_t runs, const void *args, size_t n, size_t threads)
{
    share_t shares[MAX_THREADS];
    pthread_t ids[MAX_THREADS];
    int started[MAX_THREADS];
    const size_t k = (threads < (size_t)MAX_THREADS) ? threads : (size_t)MAX_THREADS;
    size_t t;

    if ((k < 2U) || (n < (size_t)PARALLEL_RUNS)) {
        runs(args, 0U, n);
        return;
    }
    for (t = 0U; t < k; t++) {
        shares[t].runs = runs;
        shares[t].args = args;
        shares[t].first = (n * t) / k;
        shares[t].last = (n * (t + 1U)) / k;
    }
    for (t = 1U; t < k; t++) {
        started[t] = (pthread_create(&ids[t], NULL, run_share, &shares[t]) == 0) ? 1 : 0;
    }
    runs(args, shares[0].first, shares[0].last);
    for (t = 1U; t < k; t++) {
        if (started[t] != 0) {
            (void)pthread_join(ids[t], NULL);
        } else {
            runs(args, shares[t].first, shares[t].last);
        }
    }
}

/* hold_step for run i: zi is changed at the sample where an actuator has no lag, xi receives
 * the state after the hold; returns the peak |applied torque| over it. */
static double step_run(const hold_model_t *m, size_t i, double zi[HOLD_STATES],
                       double xi[HOLD_STATES], double u_cmd, double ankle_cmd, double hold,
                       double push, double disturbance)
{
    const hold_run_t run = {m, i, u_cmd, ankle_cmd, push, disturbance};
    const double dt = hold / (double)m->substeps[i];
    double peak;
    size_t j;
    size_t s;

    zi[Z_FORCE] = direct(u_cmd, zi[Z_FORCE], m->cart_lag[i], hold, INFINITY);
    if (m->servo == 0) {
        zi[Z_TORQUE] = direct(ankle_cmd, zi[Z_TORQUE], m->ankle_lag[i], hold, m->ankle_rate_max[i]);
    }
    for (j = 0U; j < (size_t)HOLD_STATES; j++) {
        xi[j] = zi[j];
    }
    peak = fabs(zi[Z_TORQUE]);
    for (s = 0U; s < (size_t)m->substeps[i]; s++) {
        rk4(&run, xi, dt);
        peak = np_maximum(peak, fabs(xi[Z_TORQUE]));
    }
    return peak;
}

/* sim/loop/simulate.py hold_step for n runs: z is changed at the sample where an actuator has
 * no lag (as there); z_new receives the state after the hold and peak_tau the peak
 * |applied torque| over it. push and disturbance step by their strides (0: one value). */
void hold_step(const hold_model_t *m, size_t n, double *z, double *z_new, double *peak_tau,
               const double *u_cmd, const double *ankle_cmd, const double *hold,
               const double *push, size_t push_stride, const double *disturbance,
               size_t disturbance_stride)
{
    size_t i;

    for (i = 0U; i < n; i++) {
        peak_tau[i] = step_run(m, i, &z[i * (size_t)HOLD_STATES], &z_new[i * (size_t)HOLD_STATES],
                               u_cmd[i], ankle_cmd[i], hold[i], push[i * push_stride],
                               disturbance[i * disturbance_stride]);
    }
}

/* hold_path's arguments, for its shares. */
typedef struct {
    const hold_model_t *m;
    size_t n;
    size_t samples;
    double *z;
    double *path;
    const double *u_cmd;
    const double *ankle_cmd;
    const double *hold;
} path_args_t;

static void path_runs(const void *args, size_t first, size_t last)
{
    const path_args_t *a = (const path_args_t *)args;
    const size_t width = a->n * (size_t)HOLD_STATES;
    double after[HOLD_STATES];
    size_t i;
    size_t j;
    size_t k;

    for (i = first; i < last; i++) {
        double *zi = &a->z[i * (size_t)HOLD_STATES];

        for (j = 0U; j < a->samples; j++) {
            double *at = &a->path[(j * width) + (i * (size_t)HOLD_STATES)];

            for (k = 0U; k < (size_t)HOLD_STATES; k++) {
                at[k] = zi[k];
            }
            if ((j + 1U) < a->samples) {
                (void)step_run(a->m, i, zi, after, a->u_cmd[(j * a->n) + i],
                               a->ankle_cmd[(j * a->n) + i], a->hold[i], 0.0, 0.0);
                for (k = 0U; k < (size_t)HOLD_STATES; k++) {
                    zi[k] = after[k];
                }
            }
        }
    }
}

/* hold_step sample after sample for n runs, with no push and no disturbance: path (samples x
 * n x HOLD_STATES) receives each run's z at each sample, before the sample changes an
 * actuator that has no lag (as hold_step's z before the call); u_cmd and ankle_cmd (samples - 1
 * x n) are the commands of each sample's hold; z (n x HOLD_STATES) starts at the first sample
 * and is left at the last. */
void hold_path(const hold_model_t *m, size_t n, size_t samples, double *z, double *path,
               const double *u_cmd, const double *ankle_cmd, const double *hold)
{
    const path_args_t args = {m, n, samples, z, path, u_cmd, ankle_cmd, hold};

    shared(path_runs, &args, n, m->threads);
}

typedef void (*plant_constants_t)(const double robot[], double c[]);

/* plant_<model>_constants for n runs: c (n x constants) from robot (n x robot_inputs). */
void hold_constants(plant_constants_t constants_of, size_t n, const double *robot,
                    size_t robot_inputs, double *c, size_t constants)
{
    size_t i;

    for (i = 0U; i < n; i++) {
        constants_of(&robot[i * robot_inputs], &c[i * constants]);
    }
}

/* sim/ident/identify.py _warm_up for an ankle that takes a torque command, n runs: the applied
 * force and torque (applied, n x 2) after `samples` samples from first[i] of the log's commands
 * u and tau (their NaNs zeroed), each reaching its actuator `delay` samples late (0 before the
 * log's first), through the cart's lag and the ankle's lag and slew limit, at substeps[i] RK4
 * steps a hold; from the commands that reached them the sample before first[i]. */
static double delayed(const double *command, long k, long delay)
{
    const long i = k - delay;
    return (i >= 0L) ? command[i] : 0.0;
}

typedef struct {
    const long *first;
    size_t samples;
    long delay;
    const double *u;
    const double *tau;
    const double *cart_lag;
    const double *ankle_lag;
    const double *ankle_rate_max;
    const double *hold;
    const unsigned *substeps;
    double *applied;
} warm_up_args_t;

static void warm_up_runs(const void *args, size_t first_run, size_t last_run)
{
    const warm_up_args_t *a = (const warm_up_args_t *)args;
    const long *first = a->first;
    const long delay = a->delay;
    const double *u = a->u;
    const double *tau = a->tau;
    const double *cart_lag = a->cart_lag;
    const double *ankle_lag = a->ankle_lag;
    const double *ankle_rate_max = a->ankle_rate_max;
    const double *hold = a->hold;
    const unsigned *substeps = a->substeps;
    size_t i;
    size_t j;
    size_t s;

    for (i = first_run; i < last_run; i++) {
        const double dt = hold[i] / (double)substeps[i];
        const double half = 0.5 * dt;
        const double sixth = dt / 6.0;
        double force = delayed(u, first[i] - 1L, delay);
        double torque = delayed(tau, first[i] - 1L, delay);

        for (j = 0U; j < a->samples; j++) {
            const long k = first[i] + (long)j;
            const double cu = delayed(u, k, delay);
            const double ct = delayed(tau, k, delay);

            force = direct(cu, force, cart_lag[i], hold[i], INFINITY);
            torque = direct(ct, torque, ankle_lag[i], hold[i], ankle_rate_max[i]);
            for (s = 0U; s < (size_t)substeps[i]; s++) {
                const double f1 = lag_rate(cu, force, cart_lag[i], INFINITY);
                const double t1 = lag_rate(ct, torque, ankle_lag[i], ankle_rate_max[i]);
                const double f2 = lag_rate(cu, force + (half * f1), cart_lag[i], INFINITY);
                const double t2 = lag_rate(ct, torque + (half * t1), ankle_lag[i], ankle_rate_max[i]);
                const double f3 = lag_rate(cu, force + (half * f2), cart_lag[i], INFINITY);
                const double t3 = lag_rate(ct, torque + (half * t2), ankle_lag[i], ankle_rate_max[i]);
                const double f4 = lag_rate(cu, force + (dt * f3), cart_lag[i], INFINITY);
                const double t4 = lag_rate(ct, torque + (dt * t3), ankle_lag[i], ankle_rate_max[i]);

                force = force + (sixth * (((f1 + (2.0 * f2)) + (2.0 * f3)) + f4));
                torque = torque + (sixth * (((t1 + (2.0 * t2)) + (2.0 * t3)) + t4));
            }
        }
        a->applied[2U * i] = force;
        a->applied[(2U * i) + 1U] = torque;
    }
}

void hold_warm_up(size_t n, const long *first, size_t samples, long delay, const double *u,
                  const double *tau, const double *cart_lag, const double *ankle_lag,
                  const double *ankle_rate_max, const double *hold, const unsigned *substeps,
                  double *applied, size_t threads)
{
    const warm_up_args_t args = {first, samples, delay, u, tau, cart_lag, ankle_lag,
                                 ankle_rate_max, hold, substeps, applied};

    shared(warm_up_runs, &args, n, threads);
}
