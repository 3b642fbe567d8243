/* The native trajectory's state (model.h): which trajectory, how scaled. */
#ifndef TRAJECTORY_MODEL_H
#define TRAJECTORY_MODEL_H

struct ModelState {
    int number;   /* 1 .. N_TRAJECTORIES */
    double scale; /* the factor on every amplitude */
};

#endif
