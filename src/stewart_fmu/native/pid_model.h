/* The native PID's state between steps (model.h). */
#ifndef PID_MODEL_H
#define PID_MODEL_H

struct ModelState {
    double integral[6];           /* the integrators of the leg length errors (m.s) */
    double previous_reference[6]; /* the reference leg lengths of the last step (m) */
    int have_previous;            /* 0 before the first step */
};

#endif
