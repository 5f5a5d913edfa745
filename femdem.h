/* femdem.h - hierarchical FEMxDEM coupling for saturated granular rock. MIT license.
   This module is under construction: so far it only gathers the two modules it couples,
   rve.h (the DEM cell at each Gauss point) and up_fem.h (the u-p finite elements).

   USAGE
     #define RVE_IMPLEMENTATION
     #define UP_FEM_IMPLEMENTATION
     #define FEMDEM_IMPLEMENTATION
     #include "femdem.h"
*/
#ifndef FEMDEM_H_INCLUDED
#define FEMDEM_H_INCLUDED
#define FEMDEM_VERSION_MAJOR 0
#define FEMDEM_VERSION_MINOR 1
#define FEMDEM_VERSION_PATCH 0
#define FEMDEM_VERSION_STRING "0.1.0"
#include "rve.h"
#include "up_fem.h"
#endif /* FEMDEM_H_INCLUDED */
