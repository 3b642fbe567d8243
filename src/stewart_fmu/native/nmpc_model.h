/* The native NMPC's state in the core's snapshot (model.h): the controller itself is the model's own
 * memory (MODEL_OWNS_MEMORY: its arrays are sized by the horizon), saved after the snapshot. */
#ifndef NMPC_MODEL_H
#define NMPC_MODEL_H

struct ModelState {
    char unused; /* (C wants a member: all of the NMPC's state is its controller's) */
};

#endif
