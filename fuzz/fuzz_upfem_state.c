/* libFuzzer target: up_fem.h's model states (upfem_model_restore). A refused buffer must
   leave the model as it was; an accepted one must let the model step. */
#define UP_FEM_IMPLEMENTATION
#include "up_fem.h"
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    static upfem_poro_problem pb;
    static int ready = 0;
    static unsigned char *before = NULL;
    if (!ready) {
        upfem_poro_case pc;
        upfem_terzaghi_default(&pc);
        pc.ny = 2;
        if (upfem_terzaghi_init(&pb, &pc, NULL)) abort();
        before = (unsigned char *)malloc(upfem_model_state_size(&pb.model));
        ready = 1;
    }
    size_t n = upfem_model_state_size(&pb.model);
    upfem_model_save(&pb.model, before, n, NULL);
    if (upfem_model_restore(&pb.model, data, size, NULL) != UPFEM_OK) {
        unsigned char *after = (unsigned char *)malloc(n);
        upfem_model_save(&pb.model, after, n, NULL);
        if (memcmp(before, after, n)) abort();
        free(after);
    } else {
        upfem_model_step(&pb.model, 1e-3, NULL);
        upfem_model_restore(&pb.model, before, n, NULL);
    }
    return 0;
}
