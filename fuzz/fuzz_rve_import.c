/* libFuzzer target: the plain exchange format reader (rve_cell_import). The input is
   written to a scratch file, since the reader takes a path. */
#define _POSIX_C_SOURCE 200809L
#define RVE_IMPLEMENTATION
#include "rve.h"
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    static char path[64];
    if (!path[0]) snprintf(path, sizeof path, "/tmp/fuzz_rve_import_%d.txt", (int)getpid());
    FILE *f = fopen(path, "wb");
    if (!f) return 0;
    fwrite(data, 1, size, f);
    fclose(f);
    rve_params p;
    rve_params_default(&p);
    rve_cell c = { 0 };
    if (rve_cell_import(&c, &p, path, 0, NULL) == RVE_OK && rve_cell_validate(&c, NULL) != RVE_OK) abort();
    rve_cell_free(&c);
    return 0;
}
