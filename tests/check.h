/* Test helpers shared by tests/test_*.c. A test returns 0 (pass) or 1 (fail) and
   prints what it measured; a failing check prints what it saw and where. */
#ifndef FEMDEM_TEST_CHECK_H
#define FEMDEM_TEST_CHECK_H
#include <math.h>
#include <stdio.h>

typedef int (*test_fn)(void);
typedef struct test_case { const char *name; test_fn fn; } test_case;

#define CHECK(cond)                                                          \
    do {                                                                     \
        if (!(cond)) {                                                       \
            printf("    check failed %s:%d: %s\n", __FILE__, __LINE__, #cond); \
            return 1;                                                        \
        }                                                                    \
    } while (0)

/* |got - want| <= tol, with all three numbers printed on failure. */
#define CHECK_NEAR(got, want, tol)                                           \
    do {                                                                     \
        double check_g_ = (got), check_w_ = (want), check_t_ = (tol);        \
        if (!(fabs(check_g_ - check_w_) <= check_t_)) {                      \
            printf("    check failed %s:%d: %s = %.17g, want %s = %.17g, tol %.3g\n", \
                   __FILE__, __LINE__, #got, check_g_, #want, check_w_, check_t_); \
            return 1;                                                        \
        }                                                                    \
    } while (0)

/* |got - want| <= rel * |want|. */
#define CHECK_REL(got, want, rel)                                            \
    do {                                                                     \
        double check_g_ = (got), check_w_ = (want), check_r_ = (rel);        \
        if (!(fabs(check_g_ - check_w_) <= check_r_ * fabs(check_w_))) {     \
            printf("    check failed %s:%d: %s = %.17g, want %s = %.17g, rel tol %.3g (rel err %.3g)\n", \
                   __FILE__, __LINE__, #got, check_g_, #want, check_w_, check_r_, \
                   fabs(check_g_ - check_w_) / fabs(check_w_));              \
            return 1;                                                        \
        }                                                                    \
    } while (0)

#define NOTE(...) do { printf("    "); printf(__VA_ARGS__); printf("\n"); } while (0)

#endif
