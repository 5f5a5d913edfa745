/* Build check: uses the declarations only; the implementations come from link_impl.c.
   Exits 0 when a small model solves. */
#include "femdem.h"
#include "up_fem.h"
#include <math.h>
#include <stdio.h>
#include <string.h>

int main(void)
{
    upfem_poro_case pc;
    upfem_poro_problem pb;
    upfem_error err;
    upfem_terzaghi_default(&pc);
    pc.ny = 4;
    pc.drained = 0; /* impervious: the undrained pressure is uniform and exact */
    if (upfem_terzaghi_init(&pb, &pc, &err) || upfem_model_step(&pb.model, 0.0, &err)) {
        printf("link_user: %s\n", err.message);
        return 1;
    }
    double p = pb.model.p[pb.centre_node];
    int ok = fabs(p - pb.p0) < 1e-9 * pb.p0;
    printf("link_user: declarations and implementation in separate files: %s (p = %.6g, p0 = %.6g)\n",
           ok ? "ok" : "FAIL", p, pb.p0);
    upfem_poro_problem_free(&pb);
    return ok ? 0 : 1;
}
