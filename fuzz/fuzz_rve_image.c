/* libFuzzer target: rve.h's state images (rve_cell_restore, the reader behind
   rve_cell_load_file). A buffer is either refused with a status or gives a cell that
   passes rve_cell_validate and can take a DEM step. */
#define RVE_IMPLEMENTATION
#include "rve.h"
#include <stdlib.h>

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    rve_cell c = { 0 };
    if (rve_cell_restore(&c, data, size, NULL) == RVE_OK) {
        if (rve_cell_validate(&c, NULL) != RVE_OK) abort();
        const double dH[4] = { 0, 0, 0, -1e-6 };
        rve_cell_deform(&c, dH, 2, NULL);
    }
    rve_cell_free(&c);
    return 0;
}
