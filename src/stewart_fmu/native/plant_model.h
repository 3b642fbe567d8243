/* The native plant's state between steps (model.h). */
#ifndef PLANT_MODEL_H
#define PLANT_MODEL_H

struct ModelState {
    double state[12]; /* [q; q'] (m, rad, m/s, rad/s) */
};

#endif
