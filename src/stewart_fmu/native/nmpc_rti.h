/* The NMPC's real-time iteration in C: the shooting intervals, the Riccati recursion and the
 * staged QP, the twins of control/shooting.py and control/staged_qp.py.
 *
 * Arrays are laid out as the Python controller's numpy arrays are (row-major, C order): a
 * (N, 12, 12) stack of transition matrices is N row-major 12x12 blocks; the Riccati values
 * (18, 18 (N - 1)) are one row-major matrix of N - 1 blocks side by side. So the Python
 * controller's memory can be handed over as it is, and its answers compared entry by entry.
 *
 * The model's functions are CasADi's generated C (nmpc_functions.h: nmpc_stage, ...), each
 * with dense outputs. The QPs are solved by DAQP's C API, sized at run time (so one build
 * serves every horizon), with CasADi's settings and checks.
 */
#ifndef NMPC_RTI_H
#define NMPC_RTI_H

#include <stddef.h>

#define RTI_STATE 12
#define RTI_FORCES 6
#define RTI_AUGMENTED 18
#define RTI_MESSAGE 256

/* A linear quantity of one stage, y = C_x x_j + C_u u_j + C_v u_{j-1}: m x 12, m x 6, m x 6. */
typedef struct {
    int size;
    const double *c_x, *c_u, *c_v;
} RtiMap;

/* ||y_j - y_ref,j||^2_W over the stages (W: the m weights); the target is the reference's map when it tracks. */
typedef struct {
    RtiMap map;
    const double *weight;
    int tracks;
} RtiCostTerm;

/* lower <= y <= upper at every node (a map of the state, or the leg lengths) or interval; soft with a slack weight. */
typedef struct {
    int legs;        /* the six leg lengths at the nodes (map unused) */
    int force_range; /* the hard range of the forces themselves: the QP's variable bounds, no rows */
    RtiMap map;
    const double *lower, *upper;
    const double *slack_weight; /* NULL for a hard bound */
} RtiBound;

/* The problem's declaration with its numbers (control/nmpc_problem.py); copied by rti_new. */
typedef struct {
    int horizon;
    double sample_time;  /* s */
    int n_params;
    const double *params; /* the prediction model's parameter vector (rti_new adds its geometry) */
    int n_terms;
    const RtiCostTerm *terms;
    int n_bounds;
    const RtiBound *bounds;
} RtiProblem;

typedef struct RtiSolver RtiSolver;

/* A solver for the problem, or NULL (no memory, or a declaration it cannot take: message says why). */
RtiSolver *rti_new(const RtiProblem *problem, char *message, size_t size);
void rti_free(RtiSolver *solver);
/* Call the generated functions' AVX copy (avx = 1, where it is built and the processor has AVX: what
   rti_new chooses) or the portable one (avx = 0); whether the AVX copy is now called. The same bits. */
int rti_use_avx(RtiSolver *solver, int avx);

/* End states and transition matrices of the `count` intervals `which` at `states` ((N + 1) x 12) and
   `plan` (N x 6), driven by the forces plus `disturbance` (6, N); `exact`: RK4's own sensitivities. */
void rti_linearise(RtiSolver *solver, int count, const int *which, const double *states, const double *plan,
                   const double *disturbance, int exact, double *ends, double *model_a, double *model_b);
/* End states alone of the intervals `which`. */
void rti_ends(RtiSolver *solver, int count, const int *which, const double *states, const double *plan,
              const double *disturbance, double *ends);
/* Leg lengths (N x 6, m) and their Jacobians (N x 6 x 6) at the node states (N x 12). */
void rti_legs(RtiSolver *solver, const double *node_states, double *lengths, double *jacobians);
/* One RK4 interval of the sample time from x (12) under the forces u (6, N). */
void rti_interval(RtiSolver *solver, const double *x, const double *u, double *x_next);
/* Leg lengths (6, m) and their Jacobian dL/dq (6 x 6) at the pose of x (12). */
void rti_leg(RtiSolver *solver, const double *x, double *lengths, double *jacobian);
/* The forces (6, N) that give the acceleration at the pose and rate (inverse dynamics: u_s). */
void rti_hold(RtiSolver *solver, const double *pose, const double *rate, const double *acceleration, double *force);
/* The hard range of every force (6 each, N; infinite where none is declared). */
void rti_force_range(const RtiSolver *solver, double *low, double *high);
/* The states (N x 12) of RK4 intervals from x0 under `plan` plus `disturbance`. */
void rti_rollout(RtiSolver *solver, const double *x0, const double *plan, const double *disturbance,
                 double *states);
/* The Riccati equation over stages 1..N-1 with their models (N - 1 blocks): values (18 x 18 (N - 1)),
   gains (6 x 18 (N - 1)), inverses (6 x 6 (N - 1)). */
void rti_riccati_matrices(RtiSolver *solver, const double *terminal, const double *a_rest, const double *b_rest,
                          double *values, double *gains, double *inverses);

/* One step's QP data: the linearisation points and models, the weights and targets. */
typedef struct {
    const double *x0;             /* 12 */
    const double *plan;           /* N x 6 */
    const double *states;         /* (N + 1) x 12 */
    const double *ends;           /* N x 12 */
    const double *lengths;        /* N x 6 */
    const double *leg_jacobians;  /* N x 6 x 6 */
    const double *values;         /* prepared Riccati values, gains, inverses, or NULL */
    const double *gains;
    const double *inverses;
    const double *model_a;        /* N x 12 x 12 */
    const double *model_b;        /* N x 12 x 6 */
    const double *terminal;       /* 12 x 12 */
    const double *previous_force; /* 6, or NULL before the first */
    const double *bias;           /* 6 */
    const double *target;         /* N x 12: the reference at nodes 1..N, its pose less the bias */
    const double *hold;           /* N x 6: u_s */
    int full_qp_first; /* 1: straight to the full QP (its answer is the stages' before, when one would do) */
} RtiStep;

/* The staged QP (control/staged_qp.py): 0 with the forces (6N), the predicted states at nodes 1..N
   (N x 12) and an empty `message`; else nonzero, why in `message`. `stage` says which stage answered
   (1: unbounded, 2: the tracking QP, 3: the full QP). */
int rti_solve(RtiSolver *solver, const RtiStep *step, double *forces, double *predicted, int *stage, char *message,
              size_t size);
/* Whether a soft bound is active in the last answer of rti_solve (the full QP's, where the tracking QP's
   broke it): the next step's QP will likely need the full QP too, and then starts there (full_qp_first). */
int rti_soft_active(const RtiSolver *solver);

#endif
